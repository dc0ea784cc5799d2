<!-- golden MJCF for tests/test_mjcf.py::test_model_equals_the_golden_model[reduced_paper_passive]: written by the f-string builder of synergy_addon/character/mjcf.py at commit 62bd369 (file last changed in 6aa2cbd), MuJoCo 4.0.1, 2026-12-17, before the MjSpec rewrite; update on purpose with SYNERGY_UPDATE_GOLDEN=1 .venv/bin/python -m pytest tests/test_mjcf.py -->
<mujoco model="synergy_character">
  <compiler angle="radian" inertiafromgeom="false" autolimits="false">
    <lengthrange mode="none"/>
  </compiler>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 -9.81">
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
        <body name="clavicle_r" pos="0.03188571428571429 -0.02125714285714286 0.4750971428571429">
          <geom name="clavicle_r_geom" fromto="0 0 0 -0.03188571428571429 -0.16474285714285716 -0.03188571428571429" size="0.012" mass="0"/>
          <body name="humerus_r" pos="-0.03188571428571429 -0.16474285714285716 -0.03188571428571429">
            <inertial pos="0.004896582857142858 0.00748889142857143 -0.13019149714285716" mass="1.7245508982035929" diaginertia="0.013749527598778897 0.014650901416388749 0.00280427409923066"/>
            <joint name="shoulder_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 3.141592653589793" limited="true" armature="0" damping="0.8" stiffness="4.0" springref="0.5" />
            <joint name="shoulder_adduction_r" type="hinge" axis="1.0 0.0 0.0" range="-3.141592653589793 1.0471975511965976" limited="false" armature="0" damping="0.0" />
            <joint name="shoulder_rotation_r" type="hinge" axis="0.0 0.0 1.0" range="-3.141592653589793 1.5707963267948966" limited="false" armature="0" damping="0.0" />
            <geom name="humerus_r_geom" fromto="0 0 0 0.0 0.0 -0.28803428571428574" size="0.02" mass="0"/>
            <body name="ulna_r" pos="0.0 0.0 -0.28803428571428574">
              <inertial pos="0.0026890285714285716 -0.00376464 -0.11213249142857144" mass="0.6107784431137725" diaginertia="0.0034625064948962886 0.0032196010647696357 0.0005343919462786363"/>
              <joint name="elbow_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-0.17453292519943295 2.792526803190927" limited="true" armature="0" damping="0.3" stiffness="1.0" springref="1.2" />
              <geom name="ulna_r_geom" fromto="0 0 0 0.0 0.0 -0.26890285714285717" size="0.012" mass="0"/>
              <body name="radius_r" pos="0.0 0.0 0.0">
                <inertial pos="0.0026890285714285716 -0.00376464 -0.11213249142857144" mass="0.6107784431137725" diaginertia="0.0034625064948962886 0.0032196010647696357 0.0005343919462786363"/>
                <joint name="pro_sup_r" type="hinge" axis="0.0 0.0 1.0" range="-0.5235987755982988 3.141592653589793" limited="false" armature="0" damping="0.0" />
                <geom name="radius_r_geom" fromto="0 0 0 0.0 0.0 -0.26890285714285717" size="0.012" mass="0"/>
                <body name="hand_r" pos="0.0 0.0 -0.26890285714285717">
                  <inertial pos="0.007030800000000002 -0.006428160000000001 -0.07171416000000001" mass="0.4311377245508982" diaginertia="0.0011760779853873058 0.001002101952045988 0.0004453786453537726"/>
                  <joint name="wrist_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 1.5707963267948966" limited="true" armature="0" damping="0.05" stiffness="0.2" springref="-0.1" />
                  <joint name="wrist_deviation_r" type="hinge" axis="1.0 0.0 0.0" range="-0.6108652381980153 0.7853981633974483" limited="false" armature="0" damping="0.0" />
                  <geom name="hand_r_geom" fromto="0 0 0 0.0 0.0 -0.20088000000000003" size="0.012" mass="0"/>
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
    <general name="drive_pelvis_tx" joint="pelvis_tx" gainprm="1" biastype="affine" biasprm="0 -37508982.035928145 -75017.96407185629" ctrllimited="false"/>
    <general name="drive_pelvis_ty" joint="pelvis_ty" gainprm="1" biastype="affine" biasprm="0 -37508982.035928145 -75017.96407185629" ctrllimited="false"/>
    <general name="drive_pelvis_tz" joint="pelvis_tz" gainprm="1" biastype="affine" biasprm="0 -37508982.035928145 -75017.96407185629" ctrllimited="false"/>
    <general name="drive_pelvis_tilt" joint="pelvis_tilt" gainprm="1" biastype="affine" biasprm="0 -2867321.8483318537 -5734.6436966637075" ctrllimited="false"/>
    <general name="drive_pelvis_list" joint="pelvis_list" gainprm="1" biastype="affine" biasprm="0 -2952045.6668248107 -5904.091333649621" ctrllimited="false"/>
    <general name="drive_pelvis_rotation" joint="pelvis_rotation" gainprm="1" biastype="affine" biasprm="0 -626208.2944912412 -1252.4165889824826" ctrllimited="false"/>
    <general name="drive_lumbar_extension" joint="lumbar_extension" gainprm="1" biastype="affine" biasprm="0 -2767337.889100479 -5534.675778200958" ctrllimited="false"/>
    <general name="drive_lumbar_bending" joint="lumbar_bending" gainprm="1" biastype="affine" biasprm="0 -2840160.3975954074 -5680.320795190814" ctrllimited="false"/>
    <general name="drive_lumbar_rotation" joint="lumbar_rotation" gainprm="1" biastype="affine" biasprm="0 -511686.75452630105 -1023.3735090526021" ctrllimited="false"/>
    <general name="drive_shoulder_adduction_r" joint="shoulder_adduction_r" gainprm="1" biastype="affine" biasprm="0 -417212.11020316574 -834.4242204063314" ctrllimited="false"/>
    <general name="drive_shoulder_rotation_r" joint="shoulder_rotation_r" gainprm="1" biastype="affine" biasprm="0 -4521.7768810709 -9.0435537621418" ctrllimited="false"/>
    <general name="drive_pro_sup_r" joint="pro_sup_r" gainprm="1" biastype="affine" biasprm="0 -1031.9705301340412 -2.0639410602680823" ctrllimited="false"/>
    <general name="drive_wrist_deviation_r" joint="wrist_deviation_r" gainprm="1" biastype="affine" biasprm="0 -3411.2002785332015 -6.822400557066403" ctrllimited="false"/>
  </actuator>
</mujoco>
