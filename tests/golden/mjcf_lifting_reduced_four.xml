<!-- golden MJCF for tests/test_mjcf.py::test_model_equals_the_golden_model[lifting_reduced_four]: written by the f-string builder of synergy_addon/character/mjcf.py at commit 62bd369 (file last changed in 6aa2cbd), MuJoCo 4.0.1, 2026-12-17, before the MjSpec rewrite; update on purpose with SYNERGY_UPDATE_GOLDEN=1 .venv/bin/python -m pytest tests/test_mjcf.py -->
<mujoco model="synergy_character">
  <compiler angle="radian" inertiafromgeom="false" autolimits="false">
    <lengthrange mode="none"/>
  </compiler>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>
  <default>
    <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="0.8 0.7 0.6 1"/>
  </default>
  <worldbody>
    <body name="pelvis" pos="0.0 0.0 0.0">
      <inertial pos="0.0025567999999999997 0.0005478857142857143 -0.025568" mass="9.211576846307386" diaginertia="0.07835273842483849 0.06932001414411992 0.08630245749843009"/>
      <joint name="pelvis_tx" type="slide" axis="1.0 0.0 0.0" range="-50.0 50.0" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_ty" type="slide" axis="0.0 0.0 1.0" range="-5.0 5.0" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_tz" type="slide" axis="0.0 -1.0 0.0" range="-50.0 50.0" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_tilt" type="hinge" axis="0.0 -1.0 0.0" range="-3.141592653589793 3.141592653589793" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_list" type="hinge" axis="1.0 0.0 0.0" range="-3.141592653589793 3.141592653589793" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_rotation" type="hinge" axis="0.0 0.0 1.0" range="-3.141592653589793 3.141592653589793" limited="false" armature="0" damping="0.0" />
      <geom name="pelvis_geom" fromto="0 0 0 0.0 0.0 -0.09131428571428571" size="0.02" mass="0"/>
      <body name="torso" pos="0.0 0.0 0.0">
        <inertial pos="-0.01668137142857143 0.0009267428571428571 0.26875542857142853" mass="21.60179640718563" diaginertia="0.3381239239902578 0.3636339594079042 0.2898867661096175"/>
        <joint name="lumbar_extension" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 1.5707963267948966" limited="false" armature="0" damping="0.0" />
        <joint name="lumbar_bending" type="hinge" axis="1.0 0.0 0.0" range="-1.5707963267948966 1.5707963267948966" limited="false" armature="0" damping="0.0" />
        <joint name="lumbar_rotation" type="hinge" axis="0.0 0.0 1.0" range="-1.5707963267948966 1.5707963267948966" limited="false" armature="0" damping="0.0" />
        <geom name="torso_geom" fromto="0 0 0 0.0 0.0 0.46337142857142855" size="0.02" mass="0"/>
        <body name="clavicle_r" pos="0.02914285714285714 -0.01942857142857143 0.4342285714285714">
          <geom name="clavicle_r_geom" fromto="0 0 0 -0.02914285714285714 -0.15057142857142858 -0.02914285714285714" size="0.012" mass="0"/>
          <body name="humerus_r" pos="-0.02914285714285714 -0.15057142857142858 -0.02914285714285714">
            <inertial pos="0.004475371428571429 0.0068446857142857144 -0.11899222857142858" mass="1.5568862275449102" diaginertia="0.010369088749143347 0.011048852111470121 0.0021148193494610786"/>
            <joint name="shoulder_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 3.141592653589793" limited="true" armature="0" damping="0.0" stiffness="0.0" springref="0.0" />
            <joint name="shoulder_adduction_r" type="hinge" axis="1.0 0.0 0.0" range="-3.141592653589793 1.0471975511965976" limited="false" armature="0" damping="0.0" />
            <joint name="shoulder_rotation_r" type="hinge" axis="0.0 0.0 1.0" range="-3.141592653589793 1.5707963267948966" limited="false" armature="0" damping="0.0" />
            <geom name="humerus_r_geom" fromto="0 0 0 0.0 0.0 -0.26325714285714286" size="0.02" mass="0"/>
            <body name="ulna_r" pos="0.0 0.0 -0.26325714285714286">
              <inertial pos="0.0024577142857142857 -0.0034408 -0.10248668571428574" mass="0.5513972055888223" diaginertia="0.0026112196860678654 0.0024280346315605525 0.00040300711991608627"/>
              <joint name="elbow_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-0.17453292519943295 2.792526803190927" limited="true" armature="0" damping="0.0" stiffness="0.0" springref="0.0" />
              <geom name="ulna_r_geom" fromto="0 0 0 0.0 0.0 -0.24577142857142859" size="0.012" mass="0"/>
              <body name="radius_r" pos="0.0 0.0 0.0">
                <inertial pos="0.0024577142857142857 -0.0034408 -0.10248668571428574" mass="0.5513972055888223" diaginertia="0.0026112196860678654 0.0024280346315605525 0.00040300711991608627"/>
                <joint name="pro_sup_r" type="hinge" axis="0.0 0.0 1.0" range="-0.5235987755982988 3.141592653589793" limited="false" armature="0" damping="0.0" />
                <geom name="radius_r_geom" fromto="0 0 0 0.0 0.0 -0.24577142857142859" size="0.012" mass="0"/>
                <body name="hand_r" pos="0.0 0.0 -0.24577142857142859">
                  <inertial pos="0.006426000000000001 -0.0058752000000000006 -0.06554520000000001" mass="0.38922155688622756" diaginertia="0.0008869291631137728 0.0007557266241916168 0.0003358784996407186"/>
                  <joint name="wrist_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 1.5707963267948966" limited="false" armature="0" damping="0.0" />
                  <joint name="wrist_deviation_r" type="hinge" axis="1.0 0.0 0.0" range="-0.6108652381980153 0.7853981633974483" limited="false" armature="0" damping="0.0" />
                  <geom name="hand_r_geom" fromto="0 0 0 0.0 0.0 -0.1836" size="0.012" mass="0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="deltoid_anterior_tendon">
      <joint joint="shoulder_flexion_r" coef="-0.025"/>
    </fixed>
    <fixed name="deltoid_posterior_tendon">
      <joint joint="shoulder_flexion_r" coef="0.025"/>
    </fixed>
    <fixed name="biceps_tendon">
      <joint joint="elbow_flexion_r" coef="-0.04"/>
    </fixed>
    <fixed name="triceps_long_tendon">
      <joint joint="elbow_flexion_r" coef="0.022"/>
    </fixed>
  </tendon>
  <actuator>
    <general name="deltoid_anterior" tendon="deltoid_anterior_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 1142.6 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 1142.6 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.06843495408493622 0.038925045915063794" ctrllimited="true" ctrlrange="0 1"/>
    <general name="deltoid_posterior" tendon="deltoid_posterior_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 259.9 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 259.9 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.04871504591506379 0.10165495408493622" ctrllimited="true" ctrlrange="0 1"/>
    <general name="biceps" tendon="biceps_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 624.3 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 624.3 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.0997379020478639 0.027532097952136098" ctrllimited="true" ctrlrange="0 1"/>
    <general name="triceps_long" tendon="triceps_long_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 798.52 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 798.52 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.04396165387367486 0.10343834612632517" ctrllimited="true" ctrlrange="0 1"/>
    <general name="drive_pelvis_tx" joint="pelvis_tx" gainprm="1" biastype="affine" biasprm="0 -33862275.4491018 -67724.5508982036" ctrllimited="false"/>
    <general name="drive_pelvis_ty" joint="pelvis_ty" gainprm="1" biastype="affine" biasprm="0 -33862275.4491018 -67724.5508982036" ctrllimited="false"/>
    <general name="drive_pelvis_tz" joint="pelvis_tz" gainprm="1" biastype="affine" biasprm="0 -33862275.4491018 -67724.5508982036" ctrllimited="false"/>
    <general name="drive_pelvis_tilt" joint="pelvis_tilt" gainprm="1" biastype="affine" biasprm="0 -2162366.270703819 -4324.732541407638" ctrllimited="false"/>
    <general name="drive_pelvis_list" joint="pelvis_list" gainprm="1" biastype="affine" biasprm="0 -2226260.0144567173 -4452.520028913435" ctrllimited="false"/>
    <general name="drive_pelvis_rotation" joint="pelvis_rotation" gainprm="1" biastype="affine" biasprm="0 -472249.63435151306 -944.4992687030261" ctrllimited="false"/>
    <general name="drive_lumbar_extension" joint="lumbar_extension" gainprm="1" biastype="affine" biasprm="0 -2086964.2222106822 -4173.9284444213645" ctrllimited="false"/>
    <general name="drive_lumbar_bending" joint="lumbar_bending" gainprm="1" biastype="affine" biasprm="0 -2141882.6947250557 -4283.765389450111" ctrllimited="false"/>
    <general name="drive_lumbar_rotation" joint="lumbar_rotation" gainprm="1" biastype="affine" biasprm="0 -385884.1935715337 -771.7683871430673" ctrllimited="false"/>
    <general name="drive_shoulder_adduction_r" joint="shoulder_adduction_r" gainprm="1" biastype="affine" biasprm="0 -314636.9478394445 -629.2738956788891" ctrllimited="false"/>
    <general name="drive_shoulder_rotation_r" joint="shoulder_rotation_r" gainprm="1" biastype="affine" biasprm="0 -3410.059396354284 -6.820118792708568" ctrllimited="false"/>
    <general name="drive_pro_sup_r" joint="pro_sup_r" gainprm="1" biastype="affine" biasprm="0 -778.2517571302515 -1.556503514260503" ctrllimited="false"/>
    <general name="drive_wrist_flexion_r" joint="wrist_flexion_r" gainprm="1" biastype="affine" biasprm="0 -2443.9621735185633 -4.887924347037127" ctrllimited="false"/>
    <general name="drive_wrist_deviation_r" joint="wrist_deviation_r" gainprm="1" biastype="affine" biasprm="0 -2572.527541408382 -5.145055082816764" ctrllimited="false"/>
  </actuator>
</mujoco>
