<?xml version="1.0"?>
<!--
  flywing flight-control system: surface travel, actuator effectiveness (fault
  injection) and the paper's second-order throttle lag (eq. 3)

      ddT'' = -2 zeta wn dT' - wn^2 dT + wn^2 (eff_t * dt)

  JSBSim runs Propagate first in a frame, then the FCS and the forces, so the
  lag is advanced here from t_k to t_k+1 with the command of that interval,
  and the thrust of the frame (computed after it) uses the new dT, at the
  same instant as the freshly propagated rigid-body states.  Integrated once per JSBSim frame with Heun's method (explicit trapezoid,
  second-order accurate), throttle position held in [0, 1] by a hard stop that
  also stops the rate.  Properties:
    fcs/elevator-cmd-rad        in   elevator command (rad, + = trailing edge down)
    fcs/throttle-cmd-norm       in   throttle command dt (clipped to [0, 1])
    fcs/aileron-cmd-rad         in   (+ rolls right)   fcs/rudder-cmd-rad  in  (+ yaws left)
    fcs/elevator-effectiveness  in   1 = healthy, 0.8 = 20 % loss (scales the moment)
    fcs/throttle-effectiveness  in   1 = healthy, 0.8 = 20 % loss (scales the command into the lag)
    fcs/flywing/servo-model     in   0 = ideal surfaces (the paper), 1 = servo lag/rate/deadband
    fcs/throttle-pos-norm       out  dT, engine throttle position
    fcs/throttle-rate-norm_sec  out  dT', its rate (1/s)
    fcs/throttle-accel-norm_sec2 out dT'' at the frame's start (1/s^2)
-->
<system name="flywing-fcs">

  <property value="0.0">fcs/elevator-cmd-rad</property>
  <property value="0.0">fcs/aileron-cmd-rad</property>
  <property value="0.0">fcs/rudder-cmd-rad</property>
  <property value="0.0">fcs/throttle-cmd-norm</property>
  <property value="1.0">fcs/elevator-effectiveness</property>
  <property value="1.0">fcs/throttle-effectiveness</property>
  <property value="0.7">fcs/flywing/throttle-lag-zeta</property>
  <property value="20.0">fcs/flywing/throttle-lag-wn-rad_sec</property>
  <property value="0.0">fcs/flywing/servo-model</property>
  <property value="0.0">fcs/throttle-pos-norm</property>
  <property value="0.0">fcs/throttle-rate-norm_sec</property>

  <!-- Surfaces: ideal (the paper's: position = command, within the travel) or, with
       fcs/flywing/servo-model = 1, a servo: first-order lag tau = 30 ms (lag 33.3 1/s),
       rate limit 60 deg per 0.1 s (10.47 rad/s: the no-load speed class of 9-g digital
       wing servos), deadband 0.1 deg, same travel.  Both are computed every frame; the
       switch picks one, so the ideal path is the same arithmetic as before. -->
  <channel name="surfaces">
    <pure_gain name="fcs/flywing/elevator-ideal-rad">
      <input>fcs/elevator-cmd-rad</input>
      <gain>1.0</gain>
      <clipto> <min>-0.4363323129985824</min> <max>0.4363323129985824</max> </clipto>
    </pure_gain>
    <actuator name="fcs/flywing/elevator-servo-rad">
      <input>fcs/elevator-cmd-rad</input>
      <lag>33.333333333333336</lag>
      <rate_limit>10.471975511965978</rate_limit>
      <deadband_width>0.0017453292519943296</deadband_width>
      <clipto> <min>-0.4363323129985824</min> <max>0.4363323129985824</max> </clipto>
    </actuator>
    <switch name="fcs/elevator-pos-rad">
      <default value="fcs/flywing/elevator-ideal-rad"/>
      <test value="fcs/flywing/elevator-servo-rad"> fcs/flywing/servo-model == 1 </test>
    </switch>
    <fcs_function name="fcs/elevator-effective-rad">
      <function>
        <product>
          <property>fcs/elevator-pos-rad</property>
          <property>fcs/elevator-effectiveness</property>
        </product>
      </function>
    </fcs_function>
    <pure_gain name="fcs/flywing/aileron-ideal-rad">
      <input>fcs/aileron-cmd-rad</input>
      <gain>1.0</gain>
      <clipto> <min>-0.4363323129985824</min> <max>0.4363323129985824</max> </clipto>
    </pure_gain>
    <actuator name="fcs/flywing/aileron-servo-rad">
      <input>fcs/aileron-cmd-rad</input>
      <lag>33.333333333333336</lag>
      <rate_limit>10.471975511965978</rate_limit>
      <deadband_width>0.0017453292519943296</deadband_width>
      <clipto> <min>-0.4363323129985824</min> <max>0.4363323129985824</max> </clipto>
    </actuator>
    <switch name="fcs/aileron-pos-rad">
      <default value="fcs/flywing/aileron-ideal-rad"/>
      <test value="fcs/flywing/aileron-servo-rad"> fcs/flywing/servo-model == 1 </test>
    </switch>
    <pure_gain name="fcs/flywing/rudder-ideal-rad">
      <input>fcs/rudder-cmd-rad</input>
      <gain>1.0</gain>
      <clipto> <min>-0.4363323129985824</min> <max>0.4363323129985824</max> </clipto>
    </pure_gain>
    <actuator name="fcs/flywing/rudder-servo-rad">
      <input>fcs/rudder-cmd-rad</input>
      <lag>33.333333333333336</lag>
      <rate_limit>10.471975511965978</rate_limit>
      <deadband_width>0.0017453292519943296</deadband_width>
      <clipto> <min>-0.4363323129985824</min> <max>0.4363323129985824</max> </clipto>
    </actuator>
    <switch name="fcs/rudder-pos-rad">
      <default value="fcs/flywing/rudder-ideal-rad"/>
      <test value="fcs/flywing/rudder-servo-rad"> fcs/flywing/servo-model == 1 </test>
    </switch>
  </channel>

  <channel name="throttle-lag">
    <pure_gain name="fcs/throttle-cmd-clipped-norm">
      <input>fcs/throttle-cmd-norm</input>
      <gain>1.0</gain>
      <clipto> <min>0.0</min> <max>1.0</max> </clipto>
    </pure_gain>
    <!-- input to the lag: the command the engine actually receives -->
    <fcs_function name="fcs/flywing/throttle-lag-input">
      <function>
        <product>
          <property>fcs/throttle-cmd-clipped-norm</property>
          <property>fcs/throttle-effectiveness</property>
        </product>
      </function>
    </fcs_function>
    <!-- a0 = wn^2 (u - x) - 2 zeta wn v   at the start of the frame -->
    <fcs_function name="fcs/throttle-accel-norm_sec2">
      <function>
        <difference>
          <product>
            <property>fcs/flywing/throttle-lag-wn-rad_sec</property>
            <property>fcs/flywing/throttle-lag-wn-rad_sec</property>
            <difference>
              <property>fcs/flywing/throttle-lag-input</property>
              <property>fcs/throttle-pos-norm</property>
            </difference>
          </product>
          <product>
            <value>2.0</value>
            <property>fcs/flywing/throttle-lag-zeta</property>
            <property>fcs/flywing/throttle-lag-wn-rad_sec</property>
            <property>fcs/throttle-rate-norm_sec</property>
          </product>
        </difference>
      </function>
    </fcs_function>
    <!-- Heun predictor -->
    <fcs_function name="fcs/flywing/throttle-pos-pred">
      <function>
        <sum>
          <property>fcs/throttle-pos-norm</property>
          <product> <property>simulation/dt</property> <property>fcs/throttle-rate-norm_sec</property> </product>
        </sum>
      </function>
    </fcs_function>
    <fcs_function name="fcs/flywing/throttle-rate-pred">
      <function>
        <sum>
          <property>fcs/throttle-rate-norm_sec</property>
          <product> <property>simulation/dt</property> <property>fcs/throttle-accel-norm_sec2</property> </product>
        </sum>
      </function>
    </fcs_function>
    <fcs_function name="fcs/flywing/throttle-accel-pred">
      <function>
        <difference>
          <product>
            <property>fcs/flywing/throttle-lag-wn-rad_sec</property>
            <property>fcs/flywing/throttle-lag-wn-rad_sec</property>
            <difference>
              <property>fcs/flywing/throttle-lag-input</property>
              <property>fcs/flywing/throttle-pos-pred</property>
            </difference>
          </product>
          <product>
            <value>2.0</value>
            <property>fcs/flywing/throttle-lag-zeta</property>
            <property>fcs/flywing/throttle-lag-wn-rad_sec</property>
            <property>fcs/flywing/throttle-rate-pred</property>
          </product>
        </difference>
      </function>
    </fcs_function>
    <!-- Heun corrector (unclipped) -->
    <fcs_function name="fcs/flywing/throttle-pos-next">
      <function>
        <sum>
          <property>fcs/throttle-pos-norm</property>
          <product>
            <value>0.5</value>
            <property>simulation/dt</property>
            <sum>
              <property>fcs/throttle-rate-norm_sec</property>
              <property>fcs/flywing/throttle-rate-pred</property>
            </sum>
          </product>
        </sum>
      </function>
    </fcs_function>
    <fcs_function name="fcs/flywing/throttle-rate-next">
      <function>
        <sum>
          <property>fcs/throttle-rate-norm_sec</property>
          <product>
            <value>0.5</value>
            <property>simulation/dt</property>
            <sum>
              <property>fcs/throttle-accel-norm_sec2</property>
              <property>fcs/flywing/throttle-accel-pred</property>
            </sum>
          </product>
        </sum>
      </function>
    </fcs_function>
    <!-- hard stop at 0 and 1: position clipped, outward rate zeroed -->
    <fcs_function name="fcs/throttle-rate-norm_sec">
      <function>
        <ifthen>
          <or>
            <and>
              <le> <property>fcs/flywing/throttle-pos-next</property> <value>0.0</value> </le>
              <lt> <property>fcs/flywing/throttle-rate-next</property> <value>0.0</value> </lt>
            </and>
            <and>
              <ge> <property>fcs/flywing/throttle-pos-next</property> <value>1.0</value> </ge>
              <gt> <property>fcs/flywing/throttle-rate-next</property> <value>0.0</value> </gt>
            </and>
          </or>
          <value>0.0</value>
          <property>fcs/flywing/throttle-rate-next</property>
        </ifthen>
      </function>
    </fcs_function>
    <fcs_function name="fcs/throttle-pos-norm">
      <function>
        <property>fcs/flywing/throttle-pos-next</property>
      </function>
      <clipto> <min>0.0</min> <max>1.0</max> </clipto>
    </fcs_function>
  </channel>

</system>
