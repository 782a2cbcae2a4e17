<?xml version="1.0"?>
<!--
  The paper's thrust law (eq. 2), not a stock JSBSim engine:

      T = 1/2 rho Sp Cp [(KT dT)^2 - V^2]        (N, along body x, through the CG)

  with rho the local air density, V the true airspeed and dT the throttle
  position from the lag in flywing-fcs.xml.  Computed in SI here and converted
  to pounds for the external force declared in flywing.xml.
    Sp = 0.20 m^2 (the paper's Table 1; the plant writes 0.2027, the Aerosonde value it
    rounds, for prop_area = "aerosonde"), Cp = 1.0, KT = 80 m/s  (docs/model.md#op-prop-area)
-->
<system name="flywing-propulsion">
  <property value="0.20">propulsion/flywing/prop-area-m2</property>
  <property value="1.0">propulsion/flywing/c-prop</property>
  <property value="80.0">propulsion/flywing/k-motor-mps</property>

  <channel name="thrust">
    <fcs_function name="propulsion/flywing/thrust-n">
      <function>
        <product>
          <value>0.5</value>
          <!-- rho: slug/ft^3 to kg/m^3 -->
          <property>atmosphere/rho-slugs_ft3</property>
          <value>515.3788183931961</value>
          <property>propulsion/flywing/prop-area-m2</property>
          <property>propulsion/flywing/c-prop</property>
          <difference>
            <pow>
              <product>
                <property>propulsion/flywing/k-motor-mps</property>
                <property>fcs/throttle-pos-norm</property>
              </product>
              <value>2.0</value>
            </pow>
            <pow>
              <!-- V: ft/s to m/s -->
              <product> <property>velocities/vt-fps</property> <value>0.3048</value> </product>
              <value>2.0</value>
            </pow>
          </difference>
        </product>
      </function>
    </fcs_function>
    <fcs_function name="propulsion/flywing/thrust-lbs">
      <function>
        <product>
          <property>propulsion/flywing/thrust-n</property>
          <!-- N to lbf -->
          <value>0.22480894309971047</value>
        </product>
      </function>
    </fcs_function>
  </channel>
</system>
