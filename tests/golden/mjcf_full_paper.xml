<!-- golden MJCF for tests/test_mjcf.py::test_model_equals_the_golden_model[full_paper]: written by the f-string builder of synergy_addon/character/mjcf.py at commit 62bd369 (file last changed in 6aa2cbd), MuJoCo 4.0.1, 2026-12-17, before the MjSpec rewrite; update on purpose with SYNERGY_UPDATE_GOLDEN=1 .venv/bin/python -m pytest tests/test_mjcf.py -->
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
      <inertial pos="0.00279744 0.0005994514285714286 -0.027974400000000007" mass="10.203592814371257" diaginertia="0.1038966070669637 0.09191911369271125 0.11443802342950735"/>
      <joint name="pelvis_tx" type="slide" axis="1.0 0.0 0.0" range="-50.0 50.0" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_ty" type="slide" axis="0.0 0.0 1.0" range="-5.0 5.0" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_tz" type="slide" axis="0.0 -1.0 0.0" range="-50.0 50.0" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_tilt" type="hinge" axis="0.0 -1.0 0.0" range="-3.141592653589793 3.141592653589793" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_list" type="hinge" axis="1.0 0.0 0.0" range="-3.141592653589793 3.141592653589793" limited="false" armature="0" damping="0.0" />
      <joint name="pelvis_rotation" type="hinge" axis="0.0 0.0 1.0" range="-3.141592653589793 3.141592653589793" limited="false" armature="0" damping="0.0" />
      <geom name="pelvis_geom" fromto="0 0 0 0.0 0.0 -0.09990857142857144" size="0.02" mass="0"/>
      <body name="torso" pos="0.0 0.0 0.0">
        <inertial pos="-0.01825138285714286 0.0010139657142857145 0.29405005714285715" mass="23.92814371257485" diaginertia="0.4483561031431575 0.48218269528701724 0.38439309254385934"/>
        <joint name="lumbar_extension" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 1.5707963267948966" limited="false" armature="0" damping="0.0" />
        <joint name="lumbar_bending" type="hinge" axis="1.0 0.0 0.0" range="-1.5707963267948966 1.5707963267948966" limited="false" armature="0" damping="0.0" />
        <joint name="lumbar_rotation" type="hinge" axis="0.0 0.0 1.0" range="-1.5707963267948966 1.5707963267948966" limited="false" armature="0" damping="0.0" />
        <geom name="torso_geom" fromto="0 0 0 0.0 0.0 0.5069828571428572" size="0.02" mass="0"/>
        <body name="head" pos="0.0 0.0 0.5069828571428572">
          <inertial pos="-0.01607890285714286 -0.0002593371428571429 0.1439321142857143" mass="4.81437125748503" diaginertia="0.031116619482022028 0.03526118482406035 0.020237135459171458"/>
          <geom name="head_geom" fromto="0 0 0 0.0 0.0 0.2593371428571429" size="0.02" mass="0"/>
        </body>
        <body name="clavicle_r" pos="0.03188571428571429 -0.02125714285714286 0.4750971428571429">
          <geom name="clavicle_r_geom" fromto="0 0 0 -0.03188571428571429 -0.16474285714285716 -0.03188571428571429" size="0.012" mass="0"/>
          <body name="humerus_r" pos="-0.03188571428571429 -0.16474285714285716 -0.03188571428571429">
            <inertial pos="0.004896582857142858 0.00748889142857143 -0.13019149714285716" mass="1.7245508982035929" diaginertia="0.013749527598778897 0.014650901416388749 0.00280427409923066"/>
            <joint name="shoulder_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 3.141592653589793" limited="true" armature="0" damping="0.0" stiffness="0.0" springref="0.0" />
            <joint name="shoulder_adduction_r" type="hinge" axis="1.0 0.0 0.0" range="-3.141592653589793 1.0471975511965976" limited="false" armature="0" damping="0.0" />
            <joint name="shoulder_rotation_r" type="hinge" axis="0.0 0.0 1.0" range="-3.141592653589793 1.5707963267948966" limited="false" armature="0" damping="0.0" />
            <geom name="humerus_r_geom" fromto="0 0 0 0.0 0.0 -0.28803428571428574" size="0.02" mass="0"/>
            <body name="ulna_r" pos="0.0 0.0 -0.28803428571428574">
              <inertial pos="0.0026890285714285716 -0.00376464 -0.11213249142857144" mass="0.6107784431137725" diaginertia="0.0034625064948962886 0.0032196010647696357 0.0005343919462786363"/>
              <joint name="elbow_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-0.17453292519943295 2.792526803190927" limited="true" armature="0" damping="0.0" stiffness="0.0" springref="0.0" />
              <geom name="ulna_r_geom" fromto="0 0 0 0.0 0.0 -0.26890285714285717" size="0.012" mass="0"/>
              <body name="radius_r" pos="0.0 0.0 0.0">
                <inertial pos="0.0026890285714285716 -0.00376464 -0.11213249142857144" mass="0.6107784431137725" diaginertia="0.0034625064948962886 0.0032196010647696357 0.0005343919462786363"/>
                <joint name="pro_sup_r" type="hinge" axis="0.0 0.0 1.0" range="-0.5235987755982988 3.141592653589793" limited="false" armature="0" damping="0.0" />
                <geom name="radius_r_geom" fromto="0 0 0 0.0 0.0 -0.26890285714285717" size="0.012" mass="0"/>
                <body name="hand_r" pos="0.0 0.0 -0.26890285714285717">
                  <inertial pos="0.007030800000000002 -0.006428160000000001 -0.07171416000000001" mass="0.4311377245508982" diaginertia="0.0011760779853873058 0.001002101952045988 0.0004453786453537726"/>
                  <joint name="wrist_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 1.5707963267948966" limited="true" armature="0" damping="0.0" stiffness="0.0" springref="0.0" />
                  <joint name="wrist_deviation_r" type="hinge" axis="1.0 0.0 0.0" range="-0.6108652381980153 0.7853981633974483" limited="false" armature="0" damping="0.0" />
                  <geom name="hand_r_geom" fromto="0 0 0 0.0 0.0 -0.20088000000000003" size="0.012" mass="0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
        <body name="clavicle_l" pos="0.03188571428571429 0.02125714285714286 0.4750971428571429">
          <geom name="clavicle_l_geom" fromto="0 0 0 -0.03188571428571429 0.16474285714285716 -0.03188571428571429" size="0.012" mass="0"/>
          <body name="humerus_l" pos="-0.03188571428571429 0.16474285714285716 -0.03188571428571429">
            <inertial pos="0.004896582857142858 -0.00748889142857143 -0.13019149714285716" mass="1.7245508982035929" diaginertia="0.013749527598778897 0.014650901416388749 0.00280427409923066"/>
            <joint name="shoulder_flexion_l" type="hinge" axis="-0.0 -1.0 -0.0" range="-1.5707963267948966 3.141592653589793" limited="false" armature="0" damping="0.0" />
            <joint name="shoulder_adduction_l" type="hinge" axis="-1.0 0.0 -0.0" range="-3.141592653589793 1.0471975511965976" limited="false" armature="0" damping="0.0" />
            <joint name="shoulder_rotation_l" type="hinge" axis="-0.0 0.0 -1.0" range="-3.141592653589793 1.5707963267948966" limited="false" armature="0" damping="0.0" />
            <geom name="humerus_l_geom" fromto="0 0 0 0.0 0.0 -0.28803428571428574" size="0.02" mass="0"/>
            <body name="ulna_l" pos="0.0 0.0 -0.28803428571428574">
              <inertial pos="0.0026890285714285716 0.00376464 -0.11213249142857144" mass="0.6107784431137725" diaginertia="0.0034625064948962886 0.0032196010647696357 0.0005343919462786363"/>
              <joint name="elbow_flexion_l" type="hinge" axis="-0.0 -1.0 -0.0" range="-0.17453292519943295 2.792526803190927" limited="false" armature="0" damping="0.0" />
              <geom name="ulna_l_geom" fromto="0 0 0 0.0 0.0 -0.26890285714285717" size="0.012" mass="0"/>
              <body name="radius_l" pos="0.0 0.0 0.0">
                <inertial pos="0.0026890285714285716 0.00376464 -0.11213249142857144" mass="0.6107784431137725" diaginertia="0.0034625064948962886 0.0032196010647696357 0.0005343919462786363"/>
                <joint name="pro_sup_l" type="hinge" axis="-0.0 0.0 -1.0" range="-0.5235987755982988 3.141592653589793" limited="false" armature="0" damping="0.0" />
                <geom name="radius_l_geom" fromto="0 0 0 0.0 0.0 -0.26890285714285717" size="0.012" mass="0"/>
                <body name="hand_l" pos="0.0 0.0 -0.26890285714285717">
                  <inertial pos="0.007030800000000002 0.006428160000000001 -0.07171416000000001" mass="0.4311377245508982" diaginertia="0.0011760779853873058 0.001002101952045988 0.0004453786453537726"/>
                  <joint name="wrist_flexion_l" type="hinge" axis="-0.0 -1.0 -0.0" range="-1.5707963267948966 1.5707963267948966" limited="false" armature="0" damping="0.0" />
                  <joint name="wrist_deviation_l" type="hinge" axis="-1.0 0.0 -0.0" range="-0.6108652381980153 0.7853981633974483" limited="false" armature="0" damping="0.0" />
                  <geom name="hand_l_geom" fromto="0 0 0 0.0 0.0 -0.20088000000000003" size="0.012" mass="0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="femur_r" pos="0.0 -0.093 -0.09990857142857144">
        <inertial pos="-0.018825325714285714 -0.01515209142857143 -0.19697718857142857" mass="8.838323353293415" diaginertia="0.15670511296370848 0.16769869401585924 0.04192467350396481"/>
        <joint name="hip_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-0.5235987755982988 2.0943951023931953" limited="false" armature="0" damping="0.0" />
        <joint name="hip_adduction_r" type="hinge" axis="1.0 0.0 0.0" range="-0.8726646259971648 0.5235987755982988" limited="false" armature="0" damping="0.0" />
        <joint name="hip_rotation_r" type="hinge" axis="0.0 0.0 1.0" range="-0.6981317007977318 0.6981317007977318" limited="false" armature="0" damping="0.0" />
        <geom name="femur_r_geom" fromto="0 0 0 0.0 0.0 -0.45915428571428574" size="0.02" mass="0"/>
        <body name="tibia_r" pos="0.0 0.0 -0.45915428571428574">
          <inertial pos="-0.02209042285714286 -0.00322152 -0.18868902857142858" mass="3.4491017964071857" diaginertia="0.057272700163740385 0.057272700163740385 0.007305191347415864"/>
          <joint name="knee_angle_r" type="hinge" axis="0.0 1.0 0.0" range="-0.17453292519943295 2.443460952792061" limited="false" armature="0" damping="0.0" />
          <geom name="tibia_r_geom" fromto="0 0 0 0.0 0.0 -0.4602171428571429" size="0.02" mass="0"/>
          <body name="calcn_r" pos="0.0 0.0 -0.4602171428571429">
            <inertial pos="0.07430009142857143 -0.005057074285714286 -0.029369931428571427" mass="0.8622754491017964" diaginertia="0.0009427484655994919 0.004227688620819865 0.004465822316282713"/>
            <joint name="ankle_angle_r" type="hinge" axis="0.0 -1.0 0.0" range="-0.6981317007977318 0.5235987755982988" limited="false" armature="0" damping="0.0" />
            <geom name="calcn_r_geom" fromto="0 0 0 0.1797108829112324 0.0 -0.07440000000000001" size="0.012" mass="0"/>
            <body name="toes_r" pos="0.1797108829112324 0.0 -0.07440000000000001">
              <geom name="toes_r_geom" fromto="0 0 0 0.05314285714285715 0.0 0.0" size="0.012" mass="0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="femur_l" pos="0.0 0.093 -0.09990857142857144">
        <inertial pos="-0.018825325714285714 0.01515209142857143 -0.19697718857142857" mass="8.838323353293415" diaginertia="0.15670511296370848 0.16769869401585924 0.04192467350396481"/>
        <joint name="hip_flexion_l" type="hinge" axis="-0.0 -1.0 -0.0" range="-0.5235987755982988 2.0943951023931953" limited="false" armature="0" damping="0.0" />
        <joint name="hip_adduction_l" type="hinge" axis="-1.0 0.0 -0.0" range="-0.8726646259971648 0.5235987755982988" limited="false" armature="0" damping="0.0" />
        <joint name="hip_rotation_l" type="hinge" axis="-0.0 0.0 -1.0" range="-0.6981317007977318 0.6981317007977318" limited="false" armature="0" damping="0.0" />
        <geom name="femur_l_geom" fromto="0 0 0 0.0 0.0 -0.45915428571428574" size="0.02" mass="0"/>
        <body name="tibia_l" pos="0.0 0.0 -0.45915428571428574">
          <inertial pos="-0.02209042285714286 0.00322152 -0.18868902857142858" mass="3.4491017964071857" diaginertia="0.057272700163740385 0.057272700163740385 0.007305191347415864"/>
          <joint name="knee_angle_l" type="hinge" axis="0.0 1.0 0.0" range="-0.17453292519943295 2.443460952792061" limited="false" armature="0" damping="0.0" />
          <geom name="tibia_l_geom" fromto="0 0 0 0.0 0.0 -0.4602171428571429" size="0.02" mass="0"/>
          <body name="calcn_l" pos="0.0 0.0 -0.4602171428571429">
            <inertial pos="0.07430009142857143 0.005057074285714286 -0.029369931428571427" mass="0.8622754491017964" diaginertia="0.0009427484655994919 0.004227688620819865 0.004465822316282713"/>
            <joint name="ankle_angle_l" type="hinge" axis="0.0 -1.0 0.0" range="-0.6981317007977318 0.5235987755982988" limited="false" armature="0" damping="0.0" />
            <geom name="calcn_l_geom" fromto="0 0 0 0.1797108829112324 0.0 -0.07440000000000001" size="0.012" mass="0"/>
            <body name="toes_l" pos="0.1797108829112324 0.0 -0.07440000000000001">
              <geom name="toes_l_geom" fromto="0 0 0 0.05314285714285715 0.0 0.0" size="0.012" mass="0"/>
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
    <fixed name="wrist_flexors_tendon">
      <joint joint="wrist_flexion_r" coef="-0.015"/>
    </fixed>
    <fixed name="wrist_extensors_tendon">
      <joint joint="wrist_flexion_r" coef="0.007"/>
    </fixed>
  </tendon>
  <actuator>
    <general name="deltoid_anterior" tendon="deltoid_anterior_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 1142.6 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 1142.6 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.06843495408493622 0.038925045915063794" ctrllimited="true" ctrlrange="0 1"/>
    <general name="deltoid_posterior" tendon="deltoid_posterior_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 259.9 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 259.9 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.04871504591506379 0.10165495408493622" ctrllimited="true" ctrlrange="0 1"/>
    <general name="biceps" tendon="biceps_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 624.3 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 624.3 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.0997379020478639 0.027532097952136098" ctrllimited="true" ctrlrange="0 1"/>
    <general name="triceps_long" tendon="triceps_long_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 798.52 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 798.52 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.04396165387367486 0.10343834612632517" ctrllimited="true" ctrlrange="0 1"/>
    <general name="wrist_flexors" tendon="wrist_flexors_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 407.9 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 407.9 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.0314 0.037680000000000005" ctrllimited="true" ctrlrange="0 1"/>
    <general name="wrist_extensors" tendon="wrist_extensors_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 192.9 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 192.9 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.0311 0.037320000000000006" ctrllimited="true" ctrlrange="0 1"/>
    <general name="drive_pelvis_tx" joint="pelvis_tx" gainprm="1" biastype="affine" biasprm="0 -72000000.0 -144000.0" ctrllimited="false"/>
    <general name="drive_pelvis_ty" joint="pelvis_ty" gainprm="1" biastype="affine" biasprm="0 -72000000.0 -144000.0" ctrllimited="false"/>
    <general name="drive_pelvis_tz" joint="pelvis_tz" gainprm="1" biastype="affine" biasprm="0 -72000000.0 -144000.0" ctrllimited="false"/>
    <general name="drive_pelvis_tilt" joint="pelvis_tilt" gainprm="1" biastype="affine" biasprm="0 -12940890.06911863 -25881.78013823726" ctrllimited="false"/>
    <general name="drive_pelvis_list" joint="pelvis_list" gainprm="1" biastype="affine" biasprm="0 -13374323.099218503 -26748.646198437003" ctrllimited="false"/>
    <general name="drive_pelvis_rotation" joint="pelvis_rotation" gainprm="1" biastype="affine" biasprm="0 -1180742.1631618196 -2361.484326323639" ctrllimited="false"/>
    <general name="drive_lumbar_extension" joint="lumbar_extension" gainprm="1" biastype="affine" biasprm="0 -5051873.178581183 -10103.746357162367" ctrllimited="false"/>
    <general name="drive_lumbar_bending" joint="lumbar_bending" gainprm="1" biastype="affine" biasprm="0 -5233902.055396815 -10467.80411079363" ctrllimited="false"/>
    <general name="drive_lumbar_rotation" joint="lumbar_rotation" gainprm="1" biastype="affine" biasprm="0 -652467.1642164502 -1304.9343284329004" ctrllimited="false"/>
    <general name="drive_shoulder_adduction_r" joint="shoulder_adduction_r" gainprm="1" biastype="affine" biasprm="0 -417212.11020316585 -834.4242204063316" ctrllimited="false"/>
    <general name="drive_shoulder_rotation_r" joint="shoulder_rotation_r" gainprm="1" biastype="affine" biasprm="0 -4521.776881070938 -9.043553762141874" ctrllimited="false"/>
    <general name="drive_pro_sup_r" joint="pro_sup_r" gainprm="1" biastype="affine" biasprm="0 -1031.9705301340505 -2.063941060268101" ctrllimited="false"/>
    <general name="drive_wrist_deviation_r" joint="wrist_deviation_r" gainprm="1" biastype="affine" biasprm="0 -3411.200278533206 -6.822400557066413" ctrllimited="false"/>
    <general name="drive_shoulder_flexion_l" joint="shoulder_flexion_l" gainprm="1" biastype="affine" biasprm="0 -417393.3443317697 -834.7866886635393" ctrllimited="false"/>
    <general name="drive_shoulder_adduction_l" joint="shoulder_adduction_l" gainprm="1" biastype="affine" biasprm="0 -417212.11020316585 -834.4242204063316" ctrllimited="false"/>
    <general name="drive_shoulder_rotation_l" joint="shoulder_rotation_l" gainprm="1" biastype="affine" biasprm="0 -4521.776881070915 -9.04355376214183" ctrllimited="false"/>
    <general name="drive_elbow_flexion_l" joint="elbow_flexion_l" gainprm="1" biastype="affine" biasprm="0 -72851.5118235575 -145.703023647115" ctrllimited="false"/>
    <general name="drive_pro_sup_l" joint="pro_sup_l" gainprm="1" biastype="affine" biasprm="0 -1031.9705301340534 -2.063941060268107" ctrllimited="false"/>
    <general name="drive_wrist_flexion_l" joint="wrist_flexion_l" gainprm="1" biastype="affine" biasprm="0 -3240.721163462053 -6.481442326924106" ctrllimited="false"/>
    <general name="drive_wrist_deviation_l" joint="wrist_deviation_l" gainprm="1" biastype="affine" biasprm="0 -3411.2002785332147 -6.8224005570664294" ctrllimited="false"/>
    <general name="drive_hip_flexion_r" joint="hip_flexion_r" gainprm="1" biastype="affine" biasprm="0 -2805435.926056529 -5610.871852113058" ctrllimited="false"/>
    <general name="drive_hip_adduction_r" joint="hip_adduction_r" gainprm="1" biastype="affine" biasprm="0 -2783668.856580937 -5567.337713161874" ctrllimited="false"/>
    <general name="drive_hip_rotation_r" joint="hip_rotation_r" gainprm="1" biastype="affine" biasprm="0 -65358.23837151475 -130.7164767430295" ctrllimited="false"/>
    <general name="drive_knee_angle_r" joint="knee_angle_r" gainprm="1" biastype="affine" biasprm="0 -397427.51389248687 -794.8550277849738" ctrllimited="false"/>
    <general name="drive_ankle_angle_r" joint="ankle_angle_r" gainprm="1" biastype="affine" biasprm="0 -9731.675986158121 -19.463351972316243" ctrllimited="false"/>
    <general name="drive_hip_flexion_l" joint="hip_flexion_l" gainprm="1" biastype="affine" biasprm="0 -2805435.926056529 -5610.871852113058" ctrllimited="false"/>
    <general name="drive_hip_adduction_l" joint="hip_adduction_l" gainprm="1" biastype="affine" biasprm="0 -2783668.856580936 -5567.337713161872" ctrllimited="false"/>
    <general name="drive_hip_rotation_l" joint="hip_rotation_l" gainprm="1" biastype="affine" biasprm="0 -65358.2383715148 -130.7164767430296" ctrllimited="false"/>
    <general name="drive_knee_angle_l" joint="knee_angle_l" gainprm="1" biastype="affine" biasprm="0 -397427.51389248687 -794.8550277849738" ctrllimited="false"/>
    <general name="drive_ankle_angle_l" joint="ankle_angle_l" gainprm="1" biastype="affine" biasprm="0 -9731.675986158121 -19.463351972316243" ctrllimited="false"/>
  </actuator>
</mujoco>
