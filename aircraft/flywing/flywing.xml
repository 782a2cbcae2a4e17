<?xml version="1.0"?>
<!--
  flywing: the small flying wing of Wang & Zhao (2025), "Composite Continuous
  High-Order Nonsingular Terminal Sliding Mode Control for Flying Wing UAVs",
  Mathematics 13, 2375, as restated in docs/model.md.

  Longitudinal model = the paper's eq. 1-3 exactly:
    L = qbar S CL, D = qbar S CD, M = qbar S c CM,
    CL = 0.28 + 3.45 alpha, CD = 0.0437 + CL^2 / k_ind, CM = -0.02338 - 0.38 alpha - 0.5 de,
    T = 1/2 rho Sp Cp [(KT dT)^2 - V^2] along body x (systems/flywing-propulsion.xml),
    second-order throttle lag (systems/flywing-fcs.xml).
  No pitch damping, no CL(de), no CD(alpha) extras: those are the Aerosonde's,
  not the paper's.  Lateral-directional data: the Aerosonde set (Beard & McLain).

  The numbers here must equal autopilot/control/params.py (AircraftParams);
  tests/test_aircraft_xml.py parses this file and compares.

  CG, aerodynamic reference point and thrust line all sit at the structural
  origin, so forces make no moment about the CG (as in the paper's model).
-->
<fdm_config name="flywing" version="2.0" release="ALPHA"
    xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
    xsi:noNamespaceSchemaLocation="http://jsbsim.sourceforge.net/JSBSim.xsd">

  <fileheader>
    <author>flywing developers</author>
    <filecreationdate>2026-12-14</filecreationdate>
    <version>0.1.0</version>
    <description>Paper-exact flying wing (Wang and Zhao 2025) on Aerosonde lateral data</description>
    <reference refID="WZ2025" author="Wang, H.; Zhao, Z." title="CCNTSM control for flying wing UAVs" date="2025"/>
    <reference refID="BM2012" author="Beard, R.; McLain, T." title="Small Unmanned Aircraft" date="2012"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.55 </wingarea>
    <wingspan unit="M"> 2.8956 </wingspan>
    <chord unit="M"> 0.18994 </chord>
    <htailarea unit="M2"> 0.0 </htailarea>
    <htailarm unit="M"> 0.0 </htailarm>
    <vtailarea unit="M2"> 0.0 </vtailarea>
    <vtailarm unit="M"> 0.0 </vtailarm>
    <location name="AERORP" unit="M">
      <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
    <location name="EYEPOINT" unit="M">
      <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
    <location name="VRP" unit="M">
      <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 0.8244 </ixx>
    <iyy unit="KG*M2"> 1.135 </iyy>
    <izz unit="KG*M2"> 1.759 </izz>
    <ixy unit="KG*M2"> 0.0 </ixy>
    <ixz unit="KG*M2"> 0.1204 </ixz>
    <iyz unit="KG*M2"> 0.0 </iyz>
    <emptywt unit="KG"> 13.5 </emptywt>
    <location name="CG" unit="M">
      <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
  </mass_balance>

  <!-- Belly skids, for a wing that rests, slides and stops on the ground (a hand or
       catapult launch, a belly landing; the paper's scenario starts in flight and never
       touches them).  Structural frame: x aft, y right, z up, from the CG.  A nose skid
       and two aft belly skids (a tripod) carry the wing level.  No wingtip contacts: each
       contact costs JSBSim ~0.25 us a step in the air too, so a tip that touches the
       ground is for the flight's checks to see, not for JSBSim.  Friction: a composite
       skid on grass, dynamic 0.35 and static 0.5 (a sledge's range on grass: 0.3-0.4);
       springs that carry the wing at 1-3 cm, damped at about 0.6 of critical. -->
  <ground_reactions>
    <contact type="STRUCTURE" name="NOSE_SKID">
      <location unit="M"> <x> -0.35 </x> <y> 0.0 </y> <z> -0.10 </z> </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.35 </dynamic_friction>
      <spring_coeff unit="N/M"> 2200.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 170.0 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_AFT_SKID">
      <location unit="M"> <x> 0.30 </x> <y> -0.30 </y> <z> -0.10 </z> </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.35 </dynamic_friction>
      <spring_coeff unit="N/M"> 2200.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 170.0 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_AFT_SKID">
      <location unit="M"> <x> 0.30 </x> <y> 0.30 </y> <z> -0.10 </z> </location>
      <static_friction> 0.5 </static_friction>
      <dynamic_friction> 0.35 </dynamic_friction>
      <spring_coeff unit="N/M"> 2200.0 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 170.0 </damping_coeff>
    </contact>
  </ground_reactions>

  <external_reactions>
    <!-- the paper's thrust, along body x through the CG (systems/flywing-propulsion.xml) -->
    <force name="thrust" frame="BODY" unit="LBS">
      <function>
        <property>propulsion/flywing/thrust-lbs</property>
      </function>
      <location unit="M"> <x> 0.0 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
      <direction> <x> 1.0 </x> <y> 0.0 </y> <z> 0.0 </z> </direction>
    </force>
  </external_reactions>

  <propulsion/>

  <system file="flywing-fcs"/>
  <system file="flywing-propulsion"/>

  <aerodynamics>

    <property value="0.43">aero/flywing/induced-drag-k</property>
    <!-- The longitudinal coefficients as properties, declared with the paper's values: the
         plant writes a mission's [aircraft] overrides over them (model error). -->
    <property value="3.45">aero/flywing/cl-alpha</property>
    <property value="0.0437">aero/flywing/cd0</property>
    <property value="-0.02338">aero/flywing/cm0</property>
    <property value="-0.38">aero/flywing/cm-alpha</property>
    <property value="-0.5">aero/flywing/cm-de</property>

    <function name="aero/flywing/CL">
      <description>Lift coefficient CL = 0.28 + 3.45 alpha (alpha in rad)</description>
      <sum>
        <value> 0.28 </value>
        <product> <property>aero/flywing/cl-alpha</property> <property>aero/alpha-rad</property> </product>
      </sum>
    </function>

    <axis name="LIFT">
      <function name="aero/force/lift-lbs">
        <description>Lift = qbar S CL</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>aero/flywing/CL</property>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/drag-lbs">
        <description>Drag = qbar S (0.0437 + CL^2 / k_ind)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <property>aero/flywing/cd0</property>
            <quotient>
              <pow> <property>aero/flywing/CL</property> <value> 2.0 </value> </pow>
              <property>aero/flywing/induced-drag-k</property>
            </quotient>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side-lbs">
        <description>Side force = qbar S (CY_beta beta + CY_dr dr)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <product> <value> -0.98 </value> <property>aero/beta-rad</property> </product>
            <product> <value> -0.17 </value> <property>fcs/rudder-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll-lbsft">
        <description>Roll moment = qbar S b (Cl_beta beta + Cl_p p b/2V + Cl_r r b/2V + Cl_da da + Cl_dr dr)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <value> -0.12 </value> <property>aero/beta-rad</property> </product>
            <product> <value> -0.26 </value> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> 0.14 </value> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> 0.08 </value> <property>fcs/aileron-pos-rad</property> </product>
            <product> <value> 0.105 </value> <property>fcs/rudder-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch-lbsft">
        <description>Pitch moment = qbar S c (-0.02338 - 0.38 alpha - 0.5 de_effective)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <sum>
            <property>aero/flywing/cm0</property>
            <product> <property>aero/flywing/cm-alpha</property> <property>aero/alpha-rad</property> </product>
            <product> <property>aero/flywing/cm-de</property> <property>fcs/elevator-effective-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw-lbsft">
        <description>Yaw moment = qbar S b (Cn_beta beta + Cn_p p b/2V + Cn_r r b/2V + Cn_da da + Cn_dr dr)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <product> <value> 0.25 </value> <property>aero/beta-rad</property> </product>
            <product> <value> 0.022 </value> <property>aero/bi2vel</property> <property>velocities/p-aero-rad_sec</property> </product>
            <product> <value> -0.35 </value> <property>aero/bi2vel</property> <property>velocities/r-aero-rad_sec</property> </product>
            <product> <value> 0.06 </value> <property>fcs/aileron-pos-rad</property> </product>
            <product> <value> -0.032 </value> <property>fcs/rudder-pos-rad</property> </product>
          </sum>
        </product>
      </function>
    </axis>

  </aerodynamics>

</fdm_config>
