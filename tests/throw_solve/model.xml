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
        <body name="clavicle_r" pos="0.03188571428571429 -0.02125714285714286 0.4750971428571429">
          <geom name="clavicle_r_geom" fromto="0 0 0 -0.03188571428571429 -0.16474285714285716 -0.03188571428571429" size="0.012" mass="0"/>
          <body name="humerus_r" pos="-0.03188571428571429 -0.16474285714285716 -0.03188571428571429">
            <inertial pos="0.004896582857142858 0.00748889142857143 -0.13019149714285716" mass="1.7245508982035929" diaginertia="0.013749527598778897 0.014650901416388749 0.00280427409923066"/>
            <joint name="shoulder_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 3.141592653589793" limited="true" armature="0" damping="1.1418681753336484" stiffness="0.0" springref="-0.00020277757218661687" />
            <joint name="shoulder_adduction_r" type="hinge" axis="1.0 0.0 0.0" range="-3.141592653589793 1.0471975511965976" limited="false" armature="0" damping="0.0" />
            <joint name="shoulder_rotation_r" type="hinge" axis="0.0 0.0 1.0" range="-3.141592653589793 1.5707963267948966" limited="false" armature="0" damping="0.0" />
            <geom name="humerus_r_geom" fromto="0 0 0 0.0 0.0 -0.28803428571428574" size="0.02" mass="0"/>
            <body name="ulna_r" pos="0.0 0.0 -0.28803428571428574">
              <inertial pos="0.0026890285714285716 -0.00376464 -0.11213249142857144" mass="0.6107784431137725" diaginertia="0.0034625064948962886 0.0032196010647696357 0.0005343919462786363"/>
              <joint name="elbow_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-0.17453292519943295 2.792526803190927" limited="true" armature="0" damping="0.12308687618409539" stiffness="1.0578766304783218" springref="-0.17453292519943295" />
              <geom name="ulna_r_geom" fromto="0 0 0 0.0 0.0 -0.26890285714285717" size="0.012" mass="0"/>
              <body name="radius_r" pos="0.0 0.0 0.0">
                <inertial pos="0.0026890285714285716 -0.00376464 -0.11213249142857144" mass="0.6107784431137725" diaginertia="0.0034625064948962886 0.0032196010647696357 0.0005343919462786363"/>
                <joint name="pro_sup_r" type="hinge" axis="0.0 0.0 1.0" range="-0.5235987755982988 3.141592653589793" limited="false" armature="0" damping="0.0" />
                <geom name="radius_r_geom" fromto="0 0 0 0.0 0.0 -0.26890285714285717" size="0.012" mass="0"/>
                <body name="hand_r" pos="0.0 0.0 -0.26890285714285717">
                  <inertial pos="0.007030800000000002 -0.006428160000000001 -0.07171416000000001" mass="0.4311377245508982" diaginertia="0.0011760779853873058 0.001002101952045988 0.0004453786453537726"/>
                  <joint name="wrist_flexion_r" type="hinge" axis="0.0 -1.0 0.0" range="-1.5707963267948966 1.5707963267948966" limited="true" armature="0" damping="0.05234373753628882" stiffness="0.09278883507777747" springref="-0.19489652054148907" />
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
      <joint joint="shoulder_flexion_r" coef="-0.013208180231569827"/>
    </fixed>
    <fixed name="deltoid_posterior_tendon">
      <joint joint="shoulder_flexion_r" coef="0.0625"/>
    </fixed>
    <fixed name="biceps_tendon">
      <joint joint="elbow_flexion_r" coef="-0.024295979434644288"/>
    </fixed>
    <fixed name="triceps_long_tendon">
      <joint joint="elbow_flexion_r" coef="0.0088"/>
    </fixed>
    <fixed name="wrist_flexors_tendon">
      <joint joint="wrist_flexion_r" coef="-0.006078323797269285"/>
    </fixed>
    <fixed name="wrist_extensors_tendon">
      <joint joint="wrist_flexion_r" coef="0.005486172293216616"/>
    </fixed>
  </tendon>
  <actuator>
    <general name="deltoid_anterior" tendon="deltoid_anterior_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 2628.3099698523256 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 2628.3099698523256 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.0724443358706308 0.03491566412936921" ctrllimited="true" ctrlrange="0 1"/>
    <general name="deltoid_posterior" tendon="deltoid_posterior_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 231.22838589601045 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 231.22838589601045 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.012977487289527391 0.13739251271047262" ctrllimited="true" ctrlrange="0 1"/>
    <general name="biceps" tendon="biceps_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 537.005073545425 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 537.005073545425 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.08682846116133157 0.040441538838668425" ctrllimited="true" ctrlrange="0 1"/>
    <general name="triceps_long" tendon="triceps_long_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 578.8630273969985 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 578.8630273969985 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.05636670391021881 0.09103329608978122" ctrllimited="true" ctrlrange="0 1"/>
    <general name="wrist_flexors" tendon="wrist_flexors_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 420.4879012921038 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 420.4879012921038 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.029760933483431527 0.039319066516568475" ctrllimited="true" ctrlrange="0 1"/>
    <general name="wrist_extensors" tendon="wrist_extensors_tendon" dyntype="none" gaintype="muscle" biastype="muscle" gainprm="0.5 1.6 292.6510151951574 1.0 0.5 1.6 10.0 1.3 1.4" biasprm="0.5 1.6 292.6510151951574 1.0 0.5 1.6 10.0 1.3 1.4" lengthrange="-0.041237074788609294 0.027182925211390714" ctrllimited="true" ctrlrange="0 1"/>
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
