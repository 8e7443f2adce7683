"""The violinist app: the command line and the pipeline that composes models, sim and policies."""

__version__ = "0.1.0"
