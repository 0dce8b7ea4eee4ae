<!--
MyoReach virtual patient: right arm, shoulder (3 hinges) and elbow (1 hinge), 15 muscle
actuators behind the 11 recorded channels.

Frame: the model's world frame has the robot base frame's axes (x right, y forward = away from
the patient, z up) with its origin at the centre of the right glenohumeral (GH) joint. The
placement of the shoulder in the robot frame is done in Python (myoreach.patient.ik).

Joints (q = 0: arm hanging beside the trunk, elbow extended, palm forward):
  shoulder_abduction  axis -y (thorax)      + = abduction (hand moves lateral, +x)
  shoulder_flexion    axis +x (after abd.)  + = flexion   (hand moves forward, +y)
  shoulder_rotation   axis +z (humerus)     + = internal rotation
  elbow_flexion       axis +x (humerus)     + = flexion

Segment lengths and masses: Holzbaur et al. 2005 (MoBL / "Stanford VA upper limb" model):
humerus GH to elbow 0.29 m, 2.03 kg; ulna + radius 1.22 kg; hand 0.46 kg, grip 0.33 m distal
of the elbow. The load (dumbbell or nothing) is body "load", its mass set at run time.

Muscles: one MuJoCo <muscle> per recorded channel (the first 11 actuators, in channel order), on
a spatial tendon from origin to insertion (with via points where the real path wraps around
bone), then four more actuators (myoreach.patient.arm_model.EXTRA_MUSCLES):
- subscapularis, teres major and teres minor, which the paper does not record but which act on
  the shoulder (Holzbaur 2005 SUBSC 1377.8 N, TMAJ 425.4 N, TMIN 354.3 N; L0 0.087, 0.162,
  0.074 m). They carry most of the humeral rotation torque in vivo; without them the static
  optimisation would load every rotation demand onto the recorded muscles (infraspinatus,
  latissimus, pectoralis) and distort the recorded pattern;
- the triceps' lateral and medial heads (TRIlat + TRImed 624.3 + 624.3 N, L0 0.114 m, humeral
  origin). The actuator "triceps_brachii" is the long head (TRIlong 798.5 N, L0 0.134 m), which
  originates on the scapula's infraglenoid tubercle and so also extends the shoulder. The
  triceps channel records the three heads together (force-weighted, see
  arm_model.CHANNEL_COMPARTMENTS).
Tendons are listed in actuator order (the loader reads moment arms by tendon index).
Maximum isometric force `force` [N] is the sum of the muscle's compartments in Holzbaur et al. 2005, Table 2 (also used by Saul et
al. 2015): DELT1 1142.6, DELT2 1142.6, DELT3 259.9, SUPSP 487.8, INFSP 1210.8,
TRIlong 798.5 (TRIlat+TRImed 624.3+624.3 apart), BIClong+BICshort 624.3+435.6, BRA 987.3, BRD 261.3,
PECM1+2+3 364.4+515.4+390.6, LAT1+2+3 389.1+389.1+281.7.
Optimal fibre lengths l0 [m] (same source): DELT1 0.098, DELT2 0.108, DELT3 0.137, SUPSP 0.068,
INFSP 0.076, TRI 0.134 (long head), BIC 0.116 (long head), BRA 0.086, BRD 0.173, PECM 0.140,
LAT 0.255. MuJoCo derives a muscle's l0 from lengthrange / (range[1] - range[0]); the Python
loader (myoreach.patient.arm_model) computes each tendon's length range over the joint ranges
and sets `range` so that the model's l0 equals the value above (tests pin it).
Origins and insertions are simplified anatomical landmarks (acromion, scapular spine,
supraspinous / infraspinous fossae, sternum, lower thoracic spine, greater tubercle, deltoid
tuberosity, intertubercular groove, olecranon, radial / ulnar tuberosity, radial styloid) in
the GH-centred frame, chosen so that moment-arm signs and magnitudes match Holzbaur 2005 Fig. 4
to within about a centimetre over the joint ranges (tests pin signs, and the abduction levers
of supraspinatus and middle deltoid against Otis et al. 1994 / Liu et al. 1997).
-->
<mujoco model="myoreach_right_arm">
  <compiler angle="degree" autolimits="true">
    <lengthrange mode="none"/>
  </compiler>
  <option timestep="0.002" gravity="0 0 -9.81"/>
  <default>
    <joint damping="0.5" armature="0.01"/>
    <muscle ctrllimited="true" ctrlrange="0 1"/>
    <site size="0.005" rgba="0.8 0.2 0.2 1"/>
    <geom contype="0" conaffinity="0" rgba="0.9 0.85 0.75 1"/>
  </default>

  <worldbody>
    <!-- thorax + scapula (fixed): muscle origins -->
    <geom name="thorax" type="box" pos="-0.17 -0.02 -0.2" size="0.14 0.09 0.22" rgba="0.7 0.7 0.8 0.3"/>
    <site name="lat_origin" pos="-0.15 -0.10 -0.25"/>
    <site name="supsp_origin" pos="-0.10 -0.01 0.045"/>
    <site name="infsp_origin" pos="-0.10 -0.07 -0.04"/>
    <site name="bic_origin" pos="0.0 0.012 0.03"/>
    <site name="delt1_origin" pos="0.02 0.035 0.035"/>
    <site name="delt2_origin" pos="0.02 0.0 0.03"/>
    <site name="delt3_origin" pos="-0.01 -0.05 0.03"/>
    <site name="pecm_origin" pos="-0.16 0.08 -0.05"/>
    <!-- unrecorded rotator-cuff / scapulohumeral muscles (EXTRA_MUSCLES) -->
    <site name="subsc_origin" pos="-0.09 -0.04 -0.03"/>
    <site name="tmaj_origin" pos="-0.10 -0.07 -0.13"/>
    <site name="tmin_origin" pos="-0.07 -0.07 -0.07"/>
    <!-- triceps long head: infraglenoid tubercle, below and behind the glenoid -->
    <site name="trilong_origin" pos="-0.005 -0.015 -0.03"/>

    <body name="humerus" pos="0 0 0">
      <joint name="shoulder_abduction" type="hinge" axis="0 -1 0" range="-30 180"/>
      <joint name="shoulder_flexion" type="hinge" axis="1 0 0" range="-60 180"/>
      <joint name="shoulder_rotation" type="hinge" axis="0 0 1" range="-90 90"/>
      <inertial pos="0 0 -0.13" mass="2.03" diaginertia="0.0133 0.0133 0.0017"/>
      <geom name="humerus_geom" type="capsule" fromto="0 0 0 0 0 -0.29" size="0.025"/>
      <!-- humeral head (r 2.5 cm): the supraspinatus tendon wraps over it, which keeps its
           abduction lever at 2.2-2.7 cm over 0-90 deg (Otis et al. 1994) -->
      <geom name="humeral_head" type="sphere" size="0.025" rgba="0.9 0.85 0.75 0.4"/>
      <site name="supsp_side" pos="0.0 0.0 0.05"/>
      <site name="subsc_side" pos="0.0 0.05 0.0"/>
      <site name="subsc_insertion" pos="0.0 0.026 0.0"/>
      <site name="tmaj_insertion" pos="-0.005 0.012 -0.06"/>
      <site name="tmin_insertion" pos="0.01 -0.02 -0.01"/>
      <site name="lat_insertion" pos="-0.01 0.015 -0.06"/>
      <site name="supsp_insertion" pos="0.025 0.0 0.01"/>
      <site name="infsp_insertion" pos="0.015 -0.02 0.01"/>
      <site name="tri_origin" pos="0.0 -0.015 -0.10"/>
      <site name="trilong_via" pos="0.0 -0.022 -0.2"/>
      <site name="bic_via_groove" pos="0.012 0.016 -0.01"/>
      <site name="bic_via_distal" pos="0.0 0.025 -0.24"/>
      <!-- middle deltoid: effective line of action (acromion over the greater tubercle to the
           deltoid tuberosity); abduction lever 1.8 cm at 0 deg rising to 3.3-3.6 cm at
           60-90 deg (Otis et al. 1994, Liu et al. 1997) -->
      <site name="delt2_insertion" pos="0.01 0.005 -0.12"/>
      <site name="delt_insertion" pos="0.015 0.005 -0.12"/>
      <site name="delt1_insertion" pos="0.015 0.01 -0.12"/>
      <site name="pecm_insertion" pos="0.01 0.02 -0.07"/>
      <site name="bra_origin" pos="0.0 0.01 -0.17"/>
      <site name="brd_origin" pos="0.02 0.02 -0.22"/>

      <body name="forearm" pos="0 0 -0.29">
        <joint name="elbow_flexion" type="hinge" axis="1 0 0" range="0 150"/>
        <inertial pos="0 0 -0.12" mass="1.22" diaginertia="0.0066 0.0066 0.0006"/>
        <geom name="forearm_geom" type="capsule" fromto="0 0 0 0 0 -0.26" size="0.02"/>
        <site name="tri_insertion" pos="0.0 -0.025 0.015"/>
        <site name="bic_insertion" pos="0.0 0.01 -0.045"/>
        <site name="bra_insertion" pos="0.0 0.008 -0.03"/>
        <site name="brd_insertion" pos="0.02 0.02 -0.24"/>
        <body name="hand" pos="0 0 -0.26">
          <inertial pos="0 0 -0.06" mass="0.46" diaginertia="0.0009 0.0009 0.0003"/>
          <geom name="hand_geom" type="box" pos="0 0 -0.06" size="0.045 0.015 0.06"/>
          <site name="grip" pos="0 0 -0.07" size="0.012" rgba="0.2 0.6 0.2 1"/>
          <body name="load" pos="0 0 -0.07">
            <inertial pos="0 0 0" mass="5.0" diaginertia="0.01 0.01 0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <spatial name="latissimus_dorsi"><site site="lat_origin"/><site site="lat_insertion"/></spatial>
    <spatial name="supraspinatus">
      <site site="supsp_origin"/><geom geom="humeral_head" sidesite="supsp_side"/>
      <site site="supsp_insertion"/>
    </spatial>
    <spatial name="infraspinatus"><site site="infsp_origin"/><site site="infsp_insertion"/></spatial>
    <spatial name="triceps_brachii">
      <site site="trilong_origin"/><site site="trilong_via"/><site site="tri_insertion"/>
    </spatial>
    <spatial name="biceps_brachii">
      <site site="bic_origin"/><site site="bic_via_groove"/><site site="bic_via_distal"/>
      <site site="bic_insertion"/>
    </spatial>
    <spatial name="anterior_deltoid"><site site="delt1_origin"/><site site="delt1_insertion"/></spatial>
    <spatial name="posterior_deltoid"><site site="delt3_origin"/><site site="delt_insertion"/></spatial>
    <spatial name="pectoralis_major"><site site="pecm_origin"/><site site="pecm_insertion"/></spatial>
    <spatial name="brachialis"><site site="bra_origin"/><site site="bra_insertion"/></spatial>
    <spatial name="brachioradialis"><site site="brd_origin"/><site site="brd_insertion"/></spatial>
    <spatial name="middle_deltoid"><site site="delt2_origin"/><site site="delt2_insertion"/></spatial>
    <spatial name="subscapularis">
      <site site="subsc_origin"/><geom geom="humeral_head" sidesite="subsc_side"/>
      <site site="subsc_insertion"/>
    </spatial>
    <spatial name="teres_major"><site site="tmaj_origin"/><site site="tmaj_insertion"/></spatial>
    <spatial name="teres_minor"><site site="tmin_origin"/><site site="tmin_insertion"/></spatial>
    <spatial name="triceps_lateral_medial">
      <site site="tri_origin"/><site site="tri_insertion"/>
    </spatial>
  </tendon>

  <!-- lengthrange is set by the loader (see header); range here is a placeholder it replaces -->
  <actuator>
    <muscle name="latissimus_dorsi" tendon="latissimus_dorsi" force="1059.9"/>
    <muscle name="supraspinatus" tendon="supraspinatus" force="487.8"/>
    <muscle name="infraspinatus" tendon="infraspinatus" force="1210.8"/>
    <muscle name="triceps_brachii" tendon="triceps_brachii" force="798.5"/>
    <muscle name="biceps_brachii" tendon="biceps_brachii" force="1059.9"/>
    <muscle name="anterior_deltoid" tendon="anterior_deltoid" force="1142.6"/>
    <muscle name="posterior_deltoid" tendon="posterior_deltoid" force="259.9"/>
    <muscle name="pectoralis_major" tendon="pectoralis_major" force="1270.4"/>
    <muscle name="brachialis" tendon="brachialis" force="987.3"/>
    <muscle name="brachioradialis" tendon="brachioradialis" force="261.3"/>
    <muscle name="middle_deltoid" tendon="middle_deltoid" force="1142.6"/>
    <muscle name="subscapularis" tendon="subscapularis" force="1377.8"/>
    <muscle name="teres_major" tendon="teres_major" force="425.4"/>
    <muscle name="teres_minor" tendon="teres_minor" force="354.3"/>
    <muscle name="triceps_lateral_medial" tendon="triceps_lateral_medial" force="1248.6"/>
  </actuator>
</mujoco>
