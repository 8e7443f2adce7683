<mujoco model="violinist">
  <!--
    A standing violinist: fixed pelvis and legs, a swaying torso and neck, two 7-joint arms,
    a violin held between the left collarbone and the chin, a bow held in the right hand.

    World: z up, metres, the player faces -y; the player's right is -x, left is +x.
    Body height H = 1.75 m. Segment lengths are fractions of H from Winter, "Biomechanics and
    Motor Control of Human Movement" (4th ed., 2009), Fig. 4.1 and Table 4.1 (Dempster's data):
    see README.md for every number. Joint ranges: AAOS normal ranges (Greene & Heckman,
    "The Clinical Measurement of Joint Motion", AAOS 1994).

    Every arm joint is named for the motion its positive angle makes, the same on both sides:
    flexion, abduction, internal rotation, pronation, wrist flexion, radial deviation. The axes
    are mirrored between the arms so that one range fits both.
  -->
  <compiler angle="radian" autolimits="true"/>

  <!-- 1/600 s physics step: 20 substeps per 1/30 s skeleton frame. -->
  <option timestep="0.0016666666666666668" integrator="implicitfast">
    <!-- Contacts are off in the dynamics: position actuators track targets and violinist.sim.checks
         measures interpenetration geometrically on the collision geoms. -->
    <flag contact="disable"/>
  </option>

  <visual>
    <!-- Shadow map 764 = 1024 texels over MuJoCo's default square, scaled by scene.xml's map
         shadowclip (the default 4096 costs 3-5x frame time on a CPU renderer; the renderer
         sets violinist.sim.render.shadow_map_size); 16x8 facets per capsule look the same at
         640x480 and render ~30 % faster than 28x16 (12x6 is 20 % faster again but shows
         facets). -->
    <quality shadowsize="764" numslices="16" numstacks="8"/>
  </visual>

  <default>
    <default class="violinist">
      <geom solref="0.004 1"/>
      <site group="4" size="0.01" rgba="1 1 0 1"/>

      <default class="visual">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
      <default class="collision">
        <geom group="3" rgba="0.5 0.5 0.5 0.3"/>
      </default>

      <!--
        Per-joint classes. kp is chosen so that each joint closes a step within a few frames
        (natural frequency 20-40 rad/s given the segment inertias of Winter's Table 4.1) and
        damping is about critical for that kp; armature keeps the small wrist joints stable at
        the 1/600 s step.
      -->
      <default class="spine">
        <!-- Torso inertia about the lumbosacral joint ~4 kg m^2: kp 2000 -> 22 rad/s. -->
        <joint damping="180" armature="0.1"/>
        <position kp="2000" inheritrange="1"/>
        <!-- Thoracolumbar sway only: AAOS flexion 80, extension 25, lateral bend 35,
             rotation 45 degrees; a violinist sways within a fraction of them. -->
        <default class="spine_flex">
          <joint axis="1 0 0" range="-0.2618 0.3491"/>   <!-- -15 .. +20 deg -->
        </default>
        <default class="spine_bend">
          <joint axis="0 1 0" range="-0.1745 0.1745"/>   <!-- +-10 deg -->
        </default>
        <default class="spine_twist">
          <joint axis="0 0 1" range="-0.2618 0.2618"/>   <!-- +-15 deg -->
        </default>
      </default>

      <default class="neck">
        <!-- Head and neck 5.7 kg (0.081 M), inertia about C7 ~0.1 kg m^2: kp 100. -->
        <joint damping="6" armature="0.01"/>
        <position kp="100" inheritrange="1"/>
        <!-- Cervical: AAOS flexion 45, extension 45, lateral bend 45, rotation 60 degrees;
             limited here to what holding the violin with the chin needs. -->
        <default class="neck_flex">
          <joint axis="1 0 0" range="-0.3491 0.6981"/>   <!-- -20 .. +40 deg -->
        </default>
        <default class="neck_tilt">
          <joint axis="0 1 0" range="-0.5236 0.5236"/>   <!-- +-30 deg -->
        </default>
        <default class="neck_turn">
          <joint axis="0 0 1" range="-0.8727 0.8727"/>   <!-- +-50 deg -->
        </default>
      </default>

      <default class="shoulder">
        <!-- Arm + bow inertia about the shoulder ~0.45 kg m^2: kp 300 -> 26 rad/s. -->
        <joint damping="25" armature="0.05"/>
        <position kp="300" inheritrange="1"/>
        <default class="shoulder_flex">
          <!-- AAOS: flexion 180, extension 60 degrees. -->
          <joint range="-1.0472 3.1416"/>
        </default>
        <default class="shoulder_abd">
          <!-- AAOS: abduction 180 degrees; cross-body adduction 50 degrees. -->
          <joint range="-0.8727 3.1416"/>
        </default>
        <default class="shoulder_rot">
          <!-- AAOS: internal rotation 70, external rotation 90 degrees. -->
          <joint range="-1.5708 1.2217"/>
        </default>
      </default>

      <default class="elbow">
        <!-- Forearm + hand + bow inertia about the elbow ~0.07 kg m^2: kp 120 -> 41 rad/s. -->
        <joint damping="6" armature="0.02"/>
        <position kp="120" inheritrange="1"/>
        <default class="elbow_flex">
          <!-- AAOS: elbow flexion 150 degrees, extension 0. -->
          <joint range="0 2.618"/>
        </default>
      </default>

      <default class="wrist">
        <!-- Hand + bow inertia about the wrist or the forearm axis ~0.013 kg m^2: kp 30. -->
        <joint damping="1.2" armature="0.01"/>
        <position kp="30" inheritrange="1"/>
        <default class="forearm_pro">
          <!-- AAOS: pronation 80, supination 80 degrees (0 = thumb forward, palm medial). -->
          <joint range="-1.3963 1.3963"/>
        </default>
        <default class="wrist_flex">
          <!-- AAOS: wrist flexion 80, extension 70 degrees. -->
          <joint range="-1.2217 1.3963"/>
        </default>
        <default class="wrist_dev">
          <!-- AAOS: radial deviation 20, ulnar deviation 30 degrees. -->
          <joint range="-0.5236 0.3491"/>
        </default>
      </default>

      <default class="finger">
        <!-- Finger joints (left hand): phalanges of 4-20 g (Buchholz et al. 1992 lengths,
             capsules of skin density) with armature 2e-4 kg m^2: kp 1.5 -> about 80 rad/s,
             damping about critical. Flexion is positive, toward the palm (-x of the hand). -->
        <joint damping="0.04" armature="0.0002"/>
        <position kp="1.5" inheritrange="1"/>
        <default class="finger_mcp">
          <!-- AAOS: MCP flexion 90, hyperextension 45 degrees. -->
          <joint axis="0 1 0" range="-0.7854 1.5708"/>
        </default>
        <default class="finger_abd">
          <!-- MCP abduction (away from the middle finger) and adduction, +-20 degrees. -->
          <joint range="-0.3491 0.3491"/>
        </default>
        <default class="finger_pip">
          <!-- AAOS: PIP flexion 100, extension 0 degrees. -->
          <joint axis="0 1 0" range="0 1.7453"/>
        </default>
        <default class="finger_dip">
          <!-- AAOS: DIP flexion 90, hyperextension 10 degrees. -->
          <joint axis="0 1 0" range="-0.1745 1.5708"/>
        </default>
        <default class="thumb_cmc">
          <!-- AAOS: thumb CMC palmar abduction 70 degrees. -->
          <joint axis="0 1 0" range="0 1.2217"/>
        </default>
        <default class="thumb_mcp">
          <!-- AAOS: thumb MCP flexion 50 degrees. -->
          <joint axis="0 -1 0" range="0 0.8727"/>
        </default>
        <default class="thumb_ip">
          <!-- AAOS: thumb IP flexion 80, hyperextension 20 degrees. -->
          <joint axis="0 -1 0" range="-0.3491 1.3963"/>
        </default>
        <default class="bow_fingers_mcp">
          <!-- The bow hand's four fingers flex together at the knuckles (the "finger stroke"),
               carrying the bow: 0 is the grip as drawn; 20 degrees straighter to 10 more
               flexed (past that the thumb, its tip held under the stick, runs out of reach)
               stays inside the AAOS MCP range above. Flexion toward the palm (+x). -->
          <joint axis="0 -0.9615 -0.2747" range="-0.3491 0.1745"/>
        </default>
        <default class="bow_thumb_cmc">
          <!-- The bow hand's thumb keeps its tip where it rests under the stick as the fingers
               turn the bow (violinist.sim.bow_grip): the CMC's two axes (in the thumb's plane
               and out of it) +-25 degrees and the MCP +-20 degrees about the grip as drawn,
               inside AAOS's CMC abduction 70 and MCP flexion 50 degrees. -->
          <joint axis="0.8447 -0.4405 0.3040" range="-0.4363 0.4363"/>
        </default>
        <default class="bow_thumb_mcp">
          <joint axis="0.8447 -0.4405 0.3040" range="-0.3491 0.3491"/>
        </default>
      </default>

      <default class="string">
        <geom type="capsule" contype="0" conaffinity="0" group="2" material="string"/>
      </default>
    </default>
  </default>

  <asset>
    <!-- What each geom is made of, as it looks (the "natural" render): dark clothes, skin,
         light hair, a varnished violin (its neck and scroll varnished maple, the bridge plain
         maple) with ebony fittings, a pernambuco bow with horsehair, metal strings. -->
    <material name="clothes" rgba="0.13 0.13 0.17 1"/>
    <material name="skin" rgba="0.87 0.68 0.56 1"/>
    <material name="hair" rgba="0.85 0.74 0.50 1"/>
    <material name="varnish" rgba="0.58 0.29 0.10 1" specular="0.6" shininess="0.6"/>
    <material name="varnished_maple" rgba="0.58 0.29 0.10 1"/>
    <material name="maple" rgba="0.86 0.73 0.52 1"/>
    <material name="ebony" rgba="0.07 0.06 0.05 1" specular="0.4"/>
    <material name="pernambuco" rgba="0.30 0.17 0.08 1"/>
    <material name="horsehair" rgba="0.94 0.91 0.82 1"/>
    <material name="string" rgba="0.80 0.80 0.76 1" specular="0.8"/>
    <!-- The "figure" render (the seed's Figure 1): "figure_<part>" colours every geom of a part
         (violinist.sim.body.geom_part), "figure_<material>" a geom of that material instead;
         each geom keeps its own material's shading. Torso green, left arm blue, right arm red. -->
    <material name="figure_torso" rgba="0.22 0.66 0.30 1"/>
    <material name="figure_left_arm" rgba="0.20 0.40 0.88 1"/>
    <material name="figure_right_arm" rgba="0.88 0.16 0.14 1"/>
    <material name="figure_violin" rgba="0.50 0.37 0.26 1"/>
    <material name="figure_bow" rgba="0.40 0.38 0.36 1"/>
    <material name="figure_horsehair" rgba="0.80 0.78 0.74 1"/>
    <material name="figure_string" rgba="0.92 0.92 0.88 1"/>
    <!-- The fingerboard (violin frame, m): its cross-sections at the nut (x = 0.489) and at
         its end (x = 0.219), each an arc of the 42 mm radius, 25 mm then 44 mm wide, over a
         flat underside; each arc is tilted across the board so that the E and G strings stand
         0.3 and 0.5 mm (under the string) above it at the nut and 3.5 and 5.5 mm (to the
         string's centre) at the end. The mesh is their convex hull (README.md). -->
    <mesh name="fingerboard" vertex="
              0.48900 -0.01250 0.01580 0.48900 -0.01042 0.01633 0.48900 -0.00833 0.01675 0.48900 -0.00625 0.01705 0.48900 -0.00417 0.01725
              0.48900 -0.00208 0.01735 0.48900 0.00000 0.01734 0.48900 0.00208 0.01723 0.48900 0.00417 0.01702 0.48900 0.00625 0.01670
              0.48900 0.00833 0.01627 0.48900 0.01042 0.01573 0.48900 0.01250 0.01508 0.48900 -0.01250 0.01008 0.48900 0.01250 0.01008
              0.21900 -0.02200 0.02038 0.21900 -0.01833 0.02216 0.21900 -0.01467 0.02349 0.21900 -0.01100 0.02444 0.21900 -0.00733 0.02502
              0.21900 -0.00367 0.02527 0.21900 0.00000 0.02520 0.21900 0.00367 0.02481 0.21900 0.00733 0.02409 0.21900 0.01100 0.02303
              0.21900 0.01467 0.02162 0.21900 0.01833 0.01982 0.21900 0.02200 0.01757 0.21900 -0.02200 0.01257 0.21900 0.02200 0.01257"/>
  </asset>

  <worldbody>
    <!-- Pelvis fixed to the world at hip height 0.530 H = 0.9275 m. -->
    <body name="pelvis" childclass="violinist" pos="0 0 0.9275">
      <site name="hip" pos="0 0 0"/>
      <!-- Hip joint centres 0.1 H apart (about half of Winter's 0.191 H hip width). -->
      <site name="right_hip" pos="-0.0875 0 0"/>
      <site name="left_hip" pos="0.0875 0 0"/>
      <!-- Knees at 0.285 H (thigh 0.245 H), ankles at 0.039 H (shank 0.246 H). -->
      <site name="right_knee" pos="-0.0875 0 -0.42875"/>
      <site name="left_knee" pos="0.0875 0 -0.42875"/>
      <geom name="torso_pelvis" class="visual" type="capsule" size="0.095"
            fromto="-0.07 0 0.03 0.07 0 0.03" material="clothes"/>
      <geom name="torso_right_thigh" class="visual" type="capsule" size="0.07"
            fromto="-0.0875 0 0 -0.0875 0 -0.42875" material="clothes"/>
      <geom name="torso_left_thigh" class="visual" type="capsule" size="0.07"
            fromto="0.0875 0 0 0.0875 0 -0.42875" material="clothes"/>
      <geom name="torso_right_shank" class="visual" type="capsule" size="0.05"
            fromto="-0.0875 0 -0.42875 -0.0875 0 -0.8593" material="clothes"/>
      <geom name="torso_left_shank" class="visual" type="capsule" size="0.05"
            fromto="0.0875 0 -0.42875 0.0875 0 -0.8593" material="clothes"/>
      <!-- Foot length 0.152 H = 0.266 m, heel 0.05 m behind the ankle. -->
      <geom name="torso_right_foot" class="visual" type="box" size="0.045 0.133 0.033"
            pos="-0.0875 -0.083 -0.8895" material="clothes"/>
      <geom name="torso_left_foot" class="visual" type="box" size="0.045 0.133 0.033"
            pos="0.0875 -0.083 -0.8895" material="clothes"/>
      <geom name="torso_pelvis_collision" class="collision" type="capsule" size="0.095"
            fromto="-0.07 0 0.03 0.07 0 0.03"/>
      <geom name="torso_thighs_collision" class="collision" type="box" size="0.16 0.075 0.2"
            pos="0 0 -0.22"/>

      <!-- Abdomen 0.139 M of M = 70 kg stays with the pelvis; the trunk bends above it. -->
      <geom name="torso_abdomen" class="visual" type="ellipsoid" size="0.14 0.095 0.17"
            pos="0 0 0.19" material="clothes"/>
      <geom name="torso_abdomen_collision" class="collision" type="ellipsoid"
            size="0.14 0.095 0.17" pos="0 0 0.19"/>

      <!-- The trunk sways about mid-trunk (T12/L1), half way from the hip to the thorax
           joint: the skeleton's spine joint is the pivot, so no bone changes length. -->
      <body name="spine" pos="0 0 0.252" gravcomp="1">
        <inertial pos="0 0 0.05" mass="1.0" diaginertia="0.01 0.01 0.01"/>
        <joint name="spine_flex" class="spine_flex"/>
        <joint name="spine_bend" class="spine_bend"/>
        <joint name="spine_twist" class="spine_twist"/>
        <site name="spine" pos="0 0 0"/>

        <!-- Thorax joint at shoulder height 0.818 H = 1.4315 m. -->
        <body name="thorax" pos="0 0 0.252" gravcomp="1">
          <!-- Thorax 0.216 M. -->
          <inertial pos="0 0 -0.13" mass="15.12" diaginertia="0.22 0.16 0.17"/>
          <site name="thorax" pos="0 0 0"/>
          <geom name="torso_chest" class="visual" type="ellipsoid" size="0.155 0.105 0.19"
                pos="0 0 -0.14" material="clothes"/>
          <geom name="torso_shoulders" class="visual" type="capsule" size="0.05"
                fromto="-0.15 0.01 -0.01 0.15 0.01 -0.01" material="clothes"/>
          <geom name="torso_chest_collision" class="collision" type="ellipsoid"
                size="0.155 0.105 0.19" pos="0 0 -0.14"/>

          <!-- The head and neck turn about the thorax joint (base of the neck), so the
               thorax-nose bone keeps its length. -->
          <body name="neck" pos="0 0 0" gravcomp="1">
            <inertial pos="0 0 0.04" mass="0.5" diaginertia="0.001 0.001 0.001"/>
            <joint name="neck_flex" class="neck_flex"/>
            <joint name="neck_tilt" class="neck_tilt"/>
            <joint name="neck_turn" class="neck_turn"/>
            <geom name="torso_neck" class="visual" type="capsule" size="0.05"
                  fromto="0 0.01 0 0 -0.01 0.14" material="skin"/>

            <body name="head" pos="0 -0.01 0.13">
              <!-- Head 0.073 M (head and neck 0.081 M). -->
              <inertial pos="0 -0.015 0.08" mass="5.1" diaginertia="0.028 0.024 0.02"/>
              <!-- Nose near 0.90 H, the top of the head at H. -->
              <site name="neck" pos="0 -0.105 0.02"/>
              <site name="head" pos="0 -0.02 0.13"/>
              <!-- Where the left jaw rests on the chinrest. -->
              <site name="chin" pos="0.045 -0.05 -0.062"/>
              <geom name="torso_skull" class="visual" type="ellipsoid" size="0.075 0.095 0.105"
                    pos="0 -0.015 0.08" material="skin"/>
              <geom name="torso_nose" class="visual" type="capsule" size="0.012"
                    fromto="0 -0.095 0.05 0 -0.11 0.015" material="skin"/>
              <geom name="torso_chin" class="visual" type="capsule" size="0.022"
                    fromto="0 -0.075 -0.04 0.045 -0.03 -0.04" material="skin"/>
              <geom name="torso_jaw_right" class="visual" type="capsule" size="0.022"
                    fromto="0 -0.075 -0.04 -0.045 -0.03 -0.04" material="clothes"/>
              <geom name="torso_hair" class="visual" type="ellipsoid" size="0.08 0.095 0.06"
                    pos="0 0.0 0.13" material="hair"/>
              <geom name="torso_skull_collision" class="collision" type="ellipsoid"
                    size="0.075 0.095 0.105" pos="0 -0.015 0.08"/>
              <geom name="torso_chin_collision" class="collision" type="capsule" size="0.022"
                    fromto="0 -0.075 -0.04 0.045 -0.03 -0.04"/>
            </body>
          </body>

          <!--
            The violin: frame at the tail end of the body on the plane of the top, x toward
            the scroll, y toward the G string side, z out of the top. Held forward-left with
            the tail on the left collarbone under the jaw: yaw -47 deg from the player's left
            (the scroll 43 deg left of straight ahead), pitch 4.5 deg (scroll up), roll
            18.5 deg about its long axis (the E side down, toward the player's right). The
            pose was chosen so that the right arm reaches the hair on every string within
            its AAOS ranges and the left hand stands beside the fingerboard (README.md, which
            also sets the hold against the pedagogy). Dimensions of a full-size (4/4)
            violin: README.md.
          -->
          <body name="violin" pos="0.048 -0.05 0.05"
                xyaxes="0.6799 -0.7291 0.0785 0.6766 0.6650 0.3163" gravcomp="1">
            <inertial pos="0.2 0 -0.02" mass="0.45" diaginertia="0.0003 0.005 0.005"/>
            <!-- Body 356 mm: lower bout 205 mm, C-bouts 110 mm, upper bout 166 mm wide;
                 ribs 30 mm plus arching: 48 mm from top to back at the centre. -->
            <geom name="violin_body" class="visual" type="ellipsoid" size="0.095 0.1025 0.024"
                  pos="0.09 0 -0.024" material="varnish"/>
            <geom name="violin_waist" class="visual" type="box" size="0.05 0.055 0.02"
                  pos="0.178 0 -0.022" material="varnish"/>
            <geom name="violin_upper_bout" class="visual" type="ellipsoid"
                  size="0.085 0.083 0.023" pos="0.271 0 -0.024" material="varnish"/>
            <!-- Neck and fingerboard: 270 mm board ending 58 mm short of the bridge (its mesh in
                 the assets). -->
            <geom name="violin_neck" class="visual" type="capsule" size="0.011"
                  fromto="0.35 0 0.003 0.49 0 0.001" material="varnished_maple"/>
            <geom name="violin_fingerboard" class="visual" type="mesh" mesh="fingerboard"
                  material="ebony"/>
            <geom name="violin_scroll" class="visual" type="box" size="0.035 0.011 0.014"
                  pos="0.526 0 0.006" material="varnished_maple"/>
            <geom name="violin_scroll_volute" class="visual" type="sphere" size="0.02"
                  pos="0.57 0 0.01" material="varnished_maple"/>
            <!-- Bridge 161 mm from the tail end (body stop 195 mm); crowned at 33 mm. -->
            <geom name="violin_bridge" class="visual" type="box" size="0.0015 0.021 0.0142"
                  pos="0.161 0 0.0142" material="maple"/>
            <geom name="violin_tailpiece" class="visual" type="box" size="0.055 0.018 0.004"
                  pos="0.075 0 0.009" material="ebony"/>
            <!-- Centre-mounted chinrest over the tailpiece, overhanging the tail end. -->
            <geom name="violin_chinrest" class="visual" type="ellipsoid" size="0.035 0.04 0.008"
                  pos="0.015 -0.011 0.008" material="ebony"/>
            <geom name="violin_body_collision" class="collision" type="ellipsoid"
                  size="0.095 0.1025 0.024" pos="0.09 0 -0.024"/>
            <geom name="violin_waist_collision" class="collision" type="box"
                  size="0.05 0.055 0.02" pos="0.178 0 -0.022"/>
            <geom name="violin_upper_bout_collision" class="collision" type="ellipsoid"
                  size="0.085 0.083 0.023" pos="0.271 0 -0.024"/>
            <geom name="violin_fingerboard_collision" class="collision" type="mesh"
                  mesh="fingerboard"/>
            <geom name="violin_neck_collision" class="collision" type="capsule" size="0.011"
                  fromto="0.35 0 0.003 0.49 0 0.001"/>
            <geom name="violin_scroll_collision" class="collision" type="box"
                  size="0.045 0.02 0.02" pos="0.54 0 0.008"/>
            <geom name="violin_chinrest_collision" class="collision" type="ellipsoid"
                  size="0.035 0.04 0.008" pos="0.015 -0.011 0.008"/>
            <!--
              Strings, nut (x = 0.489) to bridge (x = 0.161): 328 mm vibrating length.
              Bridge: 11.5 mm spacing on an arc of radius 36.8 mm through the 33 mm crown
              (D, A at 32.55 mm, G, E at 28.71 mm). Nut: 5.5 mm spacing on the 42 mm
              fingerboard radius, 18 mm above the top (D, A 17.91 mm, G, E 17.19 mm).
              Radii: G 0.40, D 0.35, A 0.30, E 0.13 mm.
            -->
            <geom name="string_G" class="string" size="0.0004"
                  fromto="0.489 0.00825 0.01719 0.161 0.01725 0.02871"/>
            <geom name="string_D" class="string" size="0.00035"
                  fromto="0.489 0.00275 0.01791 0.161 0.00575 0.03255"/>
            <geom name="string_A" class="string" size="0.0003"
                  fromto="0.489 -0.00275 0.01791 0.161 -0.00575 0.03255"/>
            <geom name="string_E" class="string" size="0.00013"
                  fromto="0.489 -0.00825 0.01719 0.161 -0.01725 0.02871"/>
            <!-- The body's ends on the top's centre line: 356 mm tail end to neck root. -->
            <site name="violin_body_tail" pos="0 0 0" size="0.001"/>
            <site name="violin_body_neck" pos="0.356 0 0" size="0.001"/>
            <site name="string_G_nut" pos="0.489 0.00825 0.01719" size="0.001"/>
            <site name="string_G_bridge" pos="0.161 0.01725 0.02871" size="0.001"/>
            <site name="string_D_nut" pos="0.489 0.00275 0.01791" size="0.001"/>
            <site name="string_D_bridge" pos="0.161 0.00575 0.03255" size="0.001"/>
            <site name="string_A_nut" pos="0.489 -0.00275 0.01791" size="0.001"/>
            <site name="string_A_bridge" pos="0.161 -0.00575 0.03255" size="0.001"/>
            <site name="string_E_nut" pos="0.489 -0.00825 0.01719" size="0.001"/>
            <site name="string_E_bridge" pos="0.161 -0.01725 0.02871" size="0.001"/>
          </body>

          <!-- Right arm. Shoulder joint centres 0.108 H either side of the midline (Winter's
               biacromial width 0.259 H less ~4 cm to each joint centre). -->
          <body name="r_upper_arm" pos="-0.189 0 0" gravcomp="1">
            <!-- Upper arm 0.028 M, CoM 0.436 L, radius of gyration 0.322 L (L = 0.186 H). -->
            <inertial pos="0 0 -0.1419" mass="1.96" diaginertia="0.0215 0.0215 0.002"/>
            <joint name="r_shoulder_flex" class="shoulder_flex" axis="-1 0 0"/>
            <joint name="r_shoulder_abd" class="shoulder_abd" axis="0 1 0"/>
            <joint name="r_shoulder_rot" class="shoulder_rot" axis="0 0 1"/>
            <site name="right_shoulder" pos="0 0 0"/>
            <geom name="right_arm_deltoid" class="visual" type="sphere" size="0.052"
                  material="clothes"/>
            <geom name="right_arm_upper" class="visual" type="capsule" size="0.042"
                  fromto="0 0 0 0 0 -0.3255" material="clothes"/>
            <geom name="right_arm_upper_collision" class="collision" type="capsule" size="0.04"
                  fromto="0 0 -0.04 0 0 -0.3255"/>
            <!-- Elbow at 0.186 H = 0.3255 m. -->
            <body name="r_forearm" pos="0 0 -0.3255" gravcomp="1">
              <!-- Forearm 0.016 M, CoM 0.430 L, radius of gyration 0.303 L (L = 0.146 H). -->
              <inertial pos="0 0 -0.1099" mass="1.12" diaginertia="0.0067 0.0067 0.0007"/>
              <joint name="r_elbow_flex" class="elbow_flex" axis="-1 0 0"/>
              <joint name="r_forearm_pro" class="forearm_pro" axis="0 0 1"/>
              <site name="right_elbow" pos="0 0 0"/>
              <geom name="right_arm_forearm" class="visual" type="capsule" size="0.034"
                    fromto="0 0 0 0 0 -0.2555" material="clothes"/>
              <geom name="right_arm_forearm_collision" class="collision" type="capsule"
                    size="0.032" fromto="0 0 -0.03 0 0 -0.2555"/>
              <!-- Wrist at 0.146 H = 0.2555 m. -->
              <body name="r_hand" pos="0 0 -0.2555" gravcomp="1">
                <!-- Hand 0.006 M, CoM 0.506 L, radius of gyration 0.297 L (L = 0.108 H). -->
                <inertial pos="0 0 -0.0956" mass="0.42" diaginertia="0.0013 0.0013 0.0003"/>
                <joint name="r_wrist_flex" class="wrist_flex" axis="0 -1 0"/>
                <joint name="r_wrist_dev" class="wrist_dev" axis="-1 0 0"/>
                <site name="right_wrist" pos="0 0 0"/>
                <!-- Hand frame: fingers along -z, palm toward +x, thumb toward -y. -->
                <geom name="right_arm_palm" class="visual" type="ellipsoid" size="0.017 0.045 0.055"
                      pos="0 0 -0.05" material="skin"/>
                <!--
                  The bow grip (Franco-Belgian placement along the stick; the four fingers
                  and the bow turn together at the knuckles, the thumb follows): thumb bent, its tip under the stick at the front of
                  the frog; middle finger over the stick opposite the thumb, ring finger over
                  the frog, little finger curved on top of the stick by the frog, index over
                  the stick toward the tip. Phalanges as capsules from each joint to the next
                  (lengths ~0.21, 0.13, 0.10 of the hand for the fingers); the stick lies at
                  the base of the fingers, where the hold the arm's reach was searched with
                  puts it (see README.md). Every phalanx rests on the bow or clears it:
                  tests/test_bow_grip.py.
                -->
                <geom name="right_arm_hand_collision" class="collision" type="box"
                      size="0.013 0.042 0.06" pos="0 0 -0.06"/>
                <body name="r_thumb_metacarpal" pos="0.0140 -0.0220 -0.0300" gravcomp="1">
                  <inertial pos="0 0 0" mass="0.001" diaginertia="1e-8 1e-8 1e-8"/>
                  <joint name="r_thumb_cmc" class="bow_thumb_cmc"/>
                  <joint name="r_thumb_cmc_abd" class="bow_thumb_cmc" axis="0.4432 0.2573 -0.8587"/>
                  <geom name="right_arm_thumb_metacarpal" class="visual" type="capsule" size="0.0100"
                        fromto="0 0 0 -0.0120 -0.0344 -0.0165" material="skin"/>
                  <body name="r_thumb_proximal" pos="-0.0120 -0.0344 -0.0165" gravcomp="1">
                    <inertial pos="0 0 -0.01" mass="0.001" diaginertia="1e-8 1e-8 1e-8"/>
                    <joint name="r_thumb_mcp" class="bow_thumb_mcp"/>
                    <geom name="right_arm_thumb_proximal" class="visual" type="capsule" size="0.0085"
                          fromto="0.0000 0.0000 0.0000 0.0156 0.0128 -0.0248" material="skin"/>
                    <geom name="right_arm_thumb_distal" class="visual" type="capsule" size="0.0066"
                          fromto="0.0156 0.0128 -0.0248 0.0186 0.0385 -0.0274" material="skin"/>
                    <site name="right_thumb_tip" pos="0.0186 0.0385 -0.0274" size="0.003"/>
                  </body>
                </body>
                <body name="r_fingers" pos="0.004 0.0005 -0.093" gravcomp="1">
                  <!--
                    The four fingers and the bow they hold turn together about the knuckle
                    line (index to little MCP), as a player's fingers flex at the frog and
                    straighten toward the tip; the bow placement sets the angle
                    (violinist.sim.bow_grip). The hand's inertial above carries the fingers'
                    mass (Winter's hand segment includes them): these bodies hold a token mass.
                  -->
                  <inertial pos="0 0 -0.02" mass="0.002" diaginertia="1e-7 1e-7 1e-7"/>
                  <joint name="r_fingers_mcp" class="bow_fingers_mcp"/>
                  <geom name="right_arm_index_proximal" class="visual" type="capsule" size="0.0085"
                        fromto="0.0000 -0.0245 -0.0070 -0.0374 -0.0388 -0.0067" material="skin"/>
                  <geom name="right_arm_index_middle" class="visual" type="capsule" size="0.0078"
                        fromto="-0.0374 -0.0388 -0.0067 -0.0306 -0.0509 -0.0263" material="skin"/>
                  <geom name="right_arm_index_distal" class="visual" type="capsule" size="0.0072"
                        fromto="-0.0306 -0.0509 -0.0263 -0.0170 -0.0549 -0.0152" material="skin"/>
                  <geom name="right_arm_middle_proximal" class="visual" type="capsule" size="0.0088"
                        fromto="0.0000 -0.0095 -0.0030 -0.0303 -0.0408 -0.0090" material="skin"/>
                  <geom name="right_arm_middle_middle" class="visual" type="capsule" size="0.0080"
                        fromto="-0.0303 -0.0408 -0.0090 -0.0123 -0.0457 -0.0298" material="skin"/>
                  <geom name="right_arm_middle_distal" class="visual" type="capsule" size="0.0074"
                        fromto="-0.0123 -0.0457 -0.0298 -0.0004 -0.0357 -0.0188" material="skin"/>
                  <geom name="right_arm_ring_proximal" class="visual" type="capsule" size="0.0083"
                        fromto="0.0000 0.0085 0.0000 0.0312 0.0302 -0.0154" material="skin"/>
                  <geom name="right_arm_ring_middle" class="visual" type="capsule" size="0.0076"
                        fromto="0.0312 0.0302 -0.0154 0.0454 0.0072 -0.0153" material="skin"/>
                  <geom name="right_arm_ring_distal" class="visual" type="capsule" size="0.0070"
                        fromto="0.0454 0.0072 -0.0153 0.0340 0.0031 -0.0006" material="skin"/>
                  <geom name="right_arm_little_proximal" class="visual" type="capsule" size="0.0072"
                        fromto="0.0000 0.0245 0.0070 0.0253 0.0372 -0.0079" material="skin"/>
                  <geom name="right_arm_little_middle" class="visual" type="capsule" size="0.0066"
                        fromto="0.0253 0.0372 -0.0079 0.0358 0.0260 0.0032" material="skin"/>
                  <geom name="right_arm_little_distal" class="visual" type="capsule" size="0.0062"
                        fromto="0.0358 0.0260 0.0032 0.0395 0.0266 0.0198" material="skin"/>
                  <site name="right_fingers_tip" pos="-0.0083 -0.0452 -0.0298" size="0.003"/>
                  <!--
                    The bow, held at its frog across the fingers, hair on the palm side. Bow
                    frame: x along the stick from the frog end to the tip, z from the hair to
                    the stick. The stick runs toward the thumb side (-y), 12 deg toward the
                    fingertips, and leaves the hand between thumb and index, 49 deg out of the
                    palm plane; the grip point, 0.06 m along the stick, lies 8 cm from the wrist
                    on the palm side. This hold lets the 7 arm joints carry the whole hair along
                    every string; the fingers' joint turns it about the knuckles (above).
                  -->
                  <body name="bow" pos="0.0693 0.0380 0.0212"
                        xyaxes="-0.7547 -0.6417 -0.1364 0 -0.2079 0.9781" gravcomp="1">
                    <!-- 60 g, balance point 0.24 m from the frog end. -->
                    <inertial pos="0.24 0 0.0" mass="0.06" diaginertia="0.000003 0.0028 0.0028"/>
                    <site name="bow_frog" pos="0 0 0" size="0.003"/>
                    <site name="bow_tip" pos="0.75 0 0" size="0.003"/>
                    <!-- Hair 650 mm, from the frog (0.07 m) to the head (0.72 m), 14 mm below
                         the stick; ribbon 10 mm wide, 0.5 mm thick. -->
                    <site name="bow_hair_frog" pos="0.07 0 -0.014" size="0.002"/>
                    <site name="bow_hair_tip" pos="0.72 0 -0.014" size="0.002"/>
                    <geom name="bow_stick" class="visual" type="capsule" size="0.0042"
                          fromto="0 0 0 0.75 0 0" material="pernambuco"/>
                    <geom name="bow_frog_block" class="visual" type="box" size="0.025 0.0065 0.008"
                          pos="0.045 0 -0.008" material="ebony"/>
                    <geom name="bow_head" class="visual" type="box" size="0.012 0.004 0.008"
                          pos="0.732 0 -0.007" material="pernambuco"/>
                    <geom name="bow_hair" class="visual" type="box" size="0.325 0.005 0.00025"
                          pos="0.395 0 -0.014" material="horsehair"/>
                    <geom name="bow_stick_collision" class="collision" type="capsule"
                          size="0.0042" fromto="0.03 0 0 0.75 0 0"/>
                    <geom name="bow_frog_collision" class="collision" type="box"
                          size="0.025 0.0065 0.008" pos="0.045 0 -0.008"/>
                  </body>
                </body>
              </body>
            </body>
          </body>

          <!-- Left arm: the mirror image of the right (axes mirrored, same ranges). -->
          <body name="l_upper_arm" pos="0.189 0 0" gravcomp="1">
            <inertial pos="0 0 -0.1419" mass="1.96" diaginertia="0.0215 0.0215 0.002"/>
            <joint name="l_shoulder_flex" class="shoulder_flex" axis="-1 0 0"/>
            <joint name="l_shoulder_abd" class="shoulder_abd" axis="0 -1 0"/>
            <joint name="l_shoulder_rot" class="shoulder_rot" axis="0 0 -1"/>
            <site name="left_shoulder" pos="0 0 0"/>
            <geom name="left_arm_deltoid" class="visual" type="sphere" size="0.052"
                  material="clothes"/>
            <geom name="left_arm_upper" class="visual" type="capsule" size="0.042"
                  fromto="0 0 0 0 0 -0.3255" material="clothes"/>
            <geom name="left_arm_upper_collision" class="collision" type="capsule" size="0.04"
                  fromto="0 0 -0.04 0 0 -0.3255"/>
            <body name="l_forearm" pos="0 0 -0.3255" gravcomp="1">
              <inertial pos="0 0 -0.1099" mass="1.12" diaginertia="0.0067 0.0067 0.0007"/>
              <joint name="l_elbow_flex" class="elbow_flex" axis="-1 0 0"/>
              <joint name="l_forearm_pro" class="forearm_pro" axis="0 0 -1"/>
              <site name="left_elbow" pos="0 0 0"/>
              <geom name="left_arm_forearm" class="visual" type="capsule" size="0.034"
                    fromto="0 0 0 0 0 -0.2555" material="clothes"/>
              <!-- Ends one radius short of the wrist: the hand's box carries the wrist (its
                   touching the violin is part of playing). -->
              <geom name="left_arm_forearm_collision" class="collision" type="capsule"
                    size="0.032" fromto="0 0 -0.03 0 0 -0.2235"/>
              <body name="l_hand" pos="0 0 -0.2555" gravcomp="1">
                <inertial pos="0 0 -0.0956" mass="0.42" diaginertia="0.0013 0.0013 0.0003"/>
                <joint name="l_wrist_flex" class="wrist_flex" axis="0 1 0"/>
                <joint name="l_wrist_dev" class="wrist_dev" axis="-1 0 0"/>
                <site name="left_wrist" pos="0 0 0"/>
                <!-- Hand frame: fingers along -z, palm toward -x, thumb toward -y; the knuckles
                     (MCP joints) lie along y, index at -y. Palm to the knuckles. -->
                <geom name="left_arm_palm" class="visual" type="ellipsoid" size="0.017 0.042 0.046"
                      pos="0 0 -0.044" material="skin"/>
                <geom name="left_arm_hand_collision" class="collision" type="box"
                      size="0.013 0.04 0.042" pos="0 0 -0.044"/>
                <!-- The index's and the little finger's base knuckles (MCP joint centres): the
                     performer's posture targets for the hand's turn. -->
                <site name="left_index_knuckle" pos="0.004 -0.027 -0.0843" size="0.002"/>
                <site name="left_little_knuckle" pos="0.004 0.026 -0.0694" size="0.002"/>
                <!-- Index finger: MCP 84.3 mm from the wrist, phalanges 50.1 / 27.0 / 18.3 mm. -->
                <body name="l_index_proximal" pos="0.004 -0.027 -0.0843" gravcomp="1">
                  <inertial pos="0 0 -0.0250" mass="0.012" diaginertia="3e-6 3e-6 5e-7"/>
                  <joint name="l_index_mcp" class="finger_mcp"/>
                  <joint name="l_index_abd" class="finger_abd" axis="-1 0 0"/>
                  <geom name="left_arm_index_proximal" class="visual" type="capsule" size="0.0085"
                        fromto="0 0 0 0 0 -0.0501" material="skin"/>
                  <body name="l_index_middle" pos="0 0 -0.0501" gravcomp="1">
                    <inertial pos="0 0 -0.0135" mass="0.006" diaginertia="6e-7 6e-7 1.5e-7"/>
                    <joint name="l_index_pip" class="finger_pip"/>
                    <geom name="left_arm_index_middle" class="visual" type="capsule" size="0.0075"
                          fromto="0 0 0 0 0 -0.0270" material="skin"/>
                    <body name="l_index_distal" pos="0 0 -0.0270" gravcomp="1">
                      <inertial pos="0 0 -0.0092" mass="0.004" diaginertia="2.5e-7 2.5e-7 7e-8"/>
                      <joint name="l_index_dip" class="finger_dip"/>
                      <geom name="left_arm_index_distal" class="visual" type="capsule" size="0.0065"
                            fromto="0 0 0 0 0 -0.0118" material="skin"/>
                      <site name="left_index_tip" pos="0 0 -0.0183" size="0.003"/>
                    </body>
                  </body>
                </body>
                <!-- Middle finger: MCP 84.1 mm from the wrist, phalanges 52.4 / 32.1 / 20.4 mm. -->
                <body name="l_middle_proximal" pos="0.004 -0.009 -0.0841" gravcomp="1">
                  <inertial pos="0 0 -0.0262" mass="0.012" diaginertia="3e-6 3e-6 5e-7"/>
                  <joint name="l_middle_mcp" class="finger_mcp"/>
                  <joint name="l_middle_abd" class="finger_abd" axis="-1 0 0"/>
                  <geom name="left_arm_middle_proximal" class="visual" type="capsule" size="0.0085"
                        fromto="0 0 0 0 0 -0.0524" material="skin"/>
                  <body name="l_middle_middle" pos="0 0 -0.0524" gravcomp="1">
                    <inertial pos="0 0 -0.0161" mass="0.006" diaginertia="6e-7 6e-7 1.5e-7"/>
                    <joint name="l_middle_pip" class="finger_pip"/>
                    <geom name="left_arm_middle_middle" class="visual" type="capsule" size="0.0075"
                          fromto="0 0 0 0 0 -0.0321" material="skin"/>
                    <body name="l_middle_distal" pos="0 0 -0.0321" gravcomp="1">
                      <inertial pos="0 0 -0.0102" mass="0.004" diaginertia="2.5e-7 2.5e-7 7e-8"/>
                      <joint name="l_middle_dip" class="finger_dip"/>
                      <geom name="left_arm_middle_distal" class="visual" type="capsule" size="0.0065"
                            fromto="0 0 0 0 0 -0.0139" material="skin"/>
                      <site name="left_middle_tip" pos="0 0 -0.0204" size="0.003"/>
                    </body>
                  </body>
                </body>
                <!-- Ring finger: MCP 77.1 mm from the wrist, phalanges 49.0 / 31.2 / 20.2 mm. -->
                <body name="l_ring_proximal" pos="0.004 0.009 -0.0771" gravcomp="1">
                  <inertial pos="0 0 -0.0245" mass="0.012" diaginertia="3e-6 3e-6 5e-7"/>
                  <joint name="l_ring_mcp" class="finger_mcp"/>
                  <joint name="l_ring_abd" class="finger_abd" axis="1 0 0"/>
                  <geom name="left_arm_ring_proximal" class="visual" type="capsule" size="0.008"
                        fromto="0 0 0 0 0 -0.0490" material="skin"/>
                  <body name="l_ring_middle" pos="0 0 -0.0490" gravcomp="1">
                    <inertial pos="0 0 -0.0156" mass="0.006" diaginertia="6e-7 6e-7 1.5e-7"/>
                    <joint name="l_ring_pip" class="finger_pip"/>
                    <geom name="left_arm_ring_middle" class="visual" type="capsule" size="0.007"
                          fromto="0 0 0 0 0 -0.0312" material="skin"/>
                    <body name="l_ring_distal" pos="0 0 -0.0312" gravcomp="1">
                      <inertial pos="0 0 -0.0101" mass="0.004" diaginertia="2.5e-7 2.5e-7 7e-8"/>
                      <joint name="l_ring_dip" class="finger_dip"/>
                      <geom name="left_arm_ring_distal" class="visual" type="capsule" size="0.0062"
                            fromto="0 0 0 0 0 -0.0140" material="skin"/>
                      <site name="left_ring_tip" pos="0 0 -0.0202" size="0.003"/>
                    </body>
                  </body>
                </body>
                <!-- Little finger: MCP 69.4 mm from the wrist, phalanges 38.9 / 22.1 / 17.6 mm. -->
                <body name="l_little_proximal" pos="0.004 0.026 -0.0694" gravcomp="1">
                  <inertial pos="0 0 -0.0195" mass="0.012" diaginertia="3e-6 3e-6 5e-7"/>
                  <joint name="l_little_mcp" class="finger_mcp"/>
                  <joint name="l_little_abd" class="finger_abd" axis="1 0 0"/>
                  <geom name="left_arm_little_proximal" class="visual" type="capsule" size="0.007"
                        fromto="0 0 0 0 0 -0.0389" material="skin"/>
                  <body name="l_little_middle" pos="0 0 -0.0389" gravcomp="1">
                    <inertial pos="0 0 -0.0111" mass="0.006" diaginertia="6e-7 6e-7 1.5e-7"/>
                    <joint name="l_little_pip" class="finger_pip"/>
                    <geom name="left_arm_little_middle" class="visual" type="capsule" size="0.0063"
                          fromto="0 0 0 0 0 -0.0221" material="skin"/>
                    <body name="l_little_distal" pos="0 0 -0.0221" gravcomp="1">
                      <inertial pos="0 0 -0.0088" mass="0.004" diaginertia="2.5e-7 2.5e-7 7e-8"/>
                      <joint name="l_little_dip" class="finger_dip"/>
                      <geom name="left_arm_little_distal" class="visual" type="capsule" size="0.0057"
                            fromto="0 0 0 0 0 -0.0119" material="skin"/>
                      <site name="left_little_tip" pos="0 0 -0.0176" size="0.003"/>
                    </body>
                  </body>
                </body>
                <!-- Thumb: metacarpal 47.4 mm from the carpometacarpal joint, phalanges 37.0 / 29.9 mm; its frame is the hand's turned so that -z runs along the thumb. -->
                <body name="l_thumb_metacarpal" pos="-0.006 -0.026 -0.022" zaxis="0.73 0.09 0.68" gravcomp="1">
                  <inertial pos="0 0 -0.0237" mass="0.02" diaginertia="5e-6 5e-6 1e-6"/>
                  <joint name="l_thumb_cmc" class="thumb_cmc"/>
                  <geom name="left_arm_thumb_metacarpal" class="visual" type="capsule" size="0.011"
                        fromto="0 0 0 0 0 -0.0474" material="skin"/>
                  <body name="l_thumb_proximal" pos="0 0 -0.0474" gravcomp="1">
                    <inertial pos="0 0 -0.0185" mass="0.008" diaginertia="1e-6 1e-6 2e-7"/>
                    <joint name="l_thumb_mcp" class="thumb_mcp"/>
                    <geom name="left_arm_thumb_proximal" class="visual" type="capsule" size="0.0085"
                          fromto="0 0 0 0 0 -0.0370" material="skin"/>
                    <body name="l_thumb_distal" pos="0 0 -0.0370" gravcomp="1">
                      <inertial pos="0 0 -0.0149" mass="0.005" diaginertia="5e-7 5e-7 1e-7"/>
                      <joint name="l_thumb_ip" class="thumb_ip"/>
                      <geom name="left_arm_thumb_distal" class="visual" type="capsule" size="0.0075"
                            fromto="0 0 0 0 0 -0.0224" material="skin"/>
                      <site name="left_thumb_tip" pos="0 0 -0.0299" size="0.003"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="spine_flex" joint="spine_flex" class="spine"/>
    <position name="spine_bend" joint="spine_bend" class="spine"/>
    <position name="spine_twist" joint="spine_twist" class="spine"/>
    <position name="neck_flex" joint="neck_flex" class="neck"/>
    <position name="neck_tilt" joint="neck_tilt" class="neck"/>
    <position name="neck_turn" joint="neck_turn" class="neck"/>
    <position name="r_shoulder_flex" joint="r_shoulder_flex" class="shoulder"/>
    <position name="r_shoulder_abd" joint="r_shoulder_abd" class="shoulder"/>
    <position name="r_shoulder_rot" joint="r_shoulder_rot" class="shoulder"/>
    <position name="r_elbow_flex" joint="r_elbow_flex" class="elbow"/>
    <position name="r_forearm_pro" joint="r_forearm_pro" class="wrist"/>
    <position name="r_wrist_flex" joint="r_wrist_flex" class="wrist"/>
    <position name="r_wrist_dev" joint="r_wrist_dev" class="wrist"/>
    <position name="r_thumb_cmc" joint="r_thumb_cmc" class="finger"/>
    <position name="r_thumb_cmc_abd" joint="r_thumb_cmc_abd" class="finger"/>
    <position name="r_thumb_mcp" joint="r_thumb_mcp" class="finger"/>
    <position name="r_fingers_mcp" joint="r_fingers_mcp" class="finger"/>
    <position name="l_shoulder_flex" joint="l_shoulder_flex" class="shoulder"/>
    <position name="l_shoulder_abd" joint="l_shoulder_abd" class="shoulder"/>
    <position name="l_shoulder_rot" joint="l_shoulder_rot" class="shoulder"/>
    <position name="l_elbow_flex" joint="l_elbow_flex" class="elbow"/>
    <position name="l_forearm_pro" joint="l_forearm_pro" class="wrist"/>
    <position name="l_wrist_flex" joint="l_wrist_flex" class="wrist"/>
    <position name="l_wrist_dev" joint="l_wrist_dev" class="wrist"/>
    <position name="l_index_mcp" joint="l_index_mcp" class="finger"/>
    <position name="l_index_abd" joint="l_index_abd" class="finger"/>
    <position name="l_index_pip" joint="l_index_pip" class="finger"/>
    <position name="l_index_dip" joint="l_index_dip" class="finger"/>
    <position name="l_middle_mcp" joint="l_middle_mcp" class="finger"/>
    <position name="l_middle_abd" joint="l_middle_abd" class="finger"/>
    <position name="l_middle_pip" joint="l_middle_pip" class="finger"/>
    <position name="l_middle_dip" joint="l_middle_dip" class="finger"/>
    <position name="l_ring_mcp" joint="l_ring_mcp" class="finger"/>
    <position name="l_ring_abd" joint="l_ring_abd" class="finger"/>
    <position name="l_ring_pip" joint="l_ring_pip" class="finger"/>
    <position name="l_ring_dip" joint="l_ring_dip" class="finger"/>
    <position name="l_little_mcp" joint="l_little_mcp" class="finger"/>
    <position name="l_little_abd" joint="l_little_abd" class="finger"/>
    <position name="l_little_pip" joint="l_little_pip" class="finger"/>
    <position name="l_little_dip" joint="l_little_dip" class="finger"/>
    <position name="l_thumb_cmc" joint="l_thumb_cmc" class="finger"/>
    <position name="l_thumb_mcp" joint="l_thumb_mcp" class="finger"/>
    <position name="l_thumb_ip" joint="l_thumb_ip" class="finger"/>
  </actuator>

  <keyframe>
    <!-- Playing position: the bow's hair at mid-length on the A string 30 mm from the
         bridge, the left first finger stopping the A string (B4), the other fingers 8 mm above
         their notes in first position, the head turned to the left with the jaw on the chinrest. Solved with violinist.sim.ik
         from the bowing frame of violinist.sim.bow and, for the left hand, its arm, fingers
         and thumb together, kept clear of the violin as the performer keeps them (README.md).
         Order: spine (3), neck (3), right arm (7), the bow hand's thumb (3) and fingers (1),
         left arm (7), the left fingers (index,
         middle, ring, little: MCP, abduction, PIP, DIP each), the left thumb (3). -->
    <key name="home"
         qpos="0.0000 0.0000 0.0000 -0.0480 0.0490 0.3393 0.9960 0.3093 0.7610 1.7754 1.0047
               0.6464 0.2031 0.0000 0.0000 0.0000 0.0000 1.1291 -0.3691 -0.8745 1.8774 -1.3963 -0.5937 -0.5236 0.5637 -0.0699
               1.0943 0.8809 0.6257 -0.1473 1.3320 0.7114 0.8747 0.1599 1.2248 0.6109 1.5708
               0.1159 0.3771 0.0170 0.0000 0.8727 1.1000"
         ctrl="0.0000 0.0000 0.0000 -0.0480 0.0490 0.3393 0.9960 0.3093 0.7610 1.7754 1.0047
               0.6464 0.2031 0.0000 0.0000 0.0000 0.0000 1.1291 -0.3691 -0.8745 1.8774 -1.3963 -0.5937 -0.5236 0.5637 -0.0699
               1.0943 0.8809 0.6257 -0.1473 1.3320 0.7114 0.8747 0.1599 1.2248 0.6109 1.5708
               0.1159 0.3771 0.0170 0.0000 0.8727 1.1000"/>
  </keyframe>
</mujoco>
