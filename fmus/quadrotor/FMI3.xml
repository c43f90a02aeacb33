<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="3.0"
  modelName="Quadrotor"
  instantiationToken="{8c5e0f2a-4b1d-4e7a-9a36-2f0c7d1b5e93}"
  description="Quadrotor rigid-body plant (ENU/FLU, quaternion attitude, first-order actuator lag, linear and quadratic drag), RK4 integration"
  generationTool="fsigc (hand-written C)"
  variableNamingConvention="flat">
  <CoSimulation
    modelIdentifier="Quadrotor"
    canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUState="true"
    canSerializeFMUState="true"
    hasEventMode="false"
    providesIntermediateUpdate="false"
    canReturnEarlyAfterIntermediateUpdate="false"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N.s2/m2"><BaseUnit kg="1" m="-1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Informational messages (instantiation)"/>
    <Category name="logStatusError" description="Errors: rejected calls and values, naming the function or variable"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="5" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s" description="Simulation time"/>
    <Float64 name="thrust_cmd" valueReference="1" description="Collective thrust command along body +z (saturated to [thrust_min, thrust_max], then lagged by tau_act)" causality="input" variability="continuous" unit="N" start="0"/>
    <Float64 name="torque_cmd_x" valueReference="2" description="Body torque command about body x (forward), saturated to +-torque_max, lagged by tau_act" causality="input" variability="continuous" unit="N.m" start="0"/>
    <Float64 name="torque_cmd_y" valueReference="3" description="Body torque command about body y (left), saturated to +-torque_max, lagged by tau_act" causality="input" variability="continuous" unit="N.m" start="0"/>
    <Float64 name="torque_cmd_z" valueReference="4" description="Body torque command about body z (up), saturated to +-torque_max, lagged by tau_act" causality="input" variability="continuous" unit="N.m" start="0"/>
    <Float64 name="a_ext_x" valueReference="5" description="External acceleration along inertial x (east), e.g. wind or noise disturbance" causality="input" variability="continuous" unit="m/s2" start="0"/>
    <Float64 name="a_ext_y" valueReference="6" description="External acceleration along inertial y (north)" causality="input" variability="continuous" unit="m/s2" start="0"/>
    <Float64 name="a_ext_z" valueReference="7" description="External acceleration along inertial z (up)" causality="input" variability="continuous" unit="m/s2" start="0"/>
    <Float64 name="mass" valueReference="10" description="Vehicle mass (> 0)" causality="parameter" variability="fixed" initial="exact" unit="kg" start="2.5"/>
    <Float64 name="Jxx" valueReference="11" description="Principal moment of inertia about body x (> 0)" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.1"/>
    <Float64 name="Jyy" valueReference="12" description="Principal moment of inertia about body y (> 0)" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.1"/>
    <Float64 name="Jzz" valueReference="13" description="Principal moment of inertia about body z (> 0)" causality="parameter" variability="fixed" initial="exact" unit="kg.m2" start="0.2"/>
    <Float64 name="g" valueReference="14" description="Gravitational acceleration, acting along inertial -z (>= 0)" causality="parameter" variability="fixed" initial="exact" unit="m/s2" start="9.81"/>
    <Float64 name="drag_lin" valueReference="15" description="Linear drag coefficient c1: force -c1 v (>= 0)" causality="parameter" variability="fixed" initial="exact" unit="N.s/m" start="0.05"/>
    <Float64 name="drag_quad" valueReference="16" description="Quadratic drag coefficient c2: force -c2 |v| v (>= 0)" causality="parameter" variability="fixed" initial="exact" unit="N.s2/m2" start="0.01"/>
    <Float64 name="tau_act" valueReference="17" description="Actuator time constant of the first-order lag on thrust and torques, solved exactly over each communication step (>= 0; 0 = no lag)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.015"/>
    <Float64 name="thrust_min" valueReference="18" description="Lower thrust limit (&lt;= thrust_max)" causality="parameter" variability="fixed" initial="exact" unit="N" start="0"/>
    <Float64 name="thrust_max" valueReference="19" description="Upper thrust limit" causality="parameter" variability="fixed" initial="exact" unit="N" start="60"/>
    <Float64 name="torque_max" valueReference="20" description="Torque limit, symmetric on each body axis (>= 0)" causality="parameter" variability="fixed" initial="exact" unit="N.m" start="2"/>
    <Float64 name="h_max" valueReference="21" description="Largest internal RK4 step of the rigid body; a communication step h is split into ceil(h/h_max) equal sub-steps, preceded by shorter ones while a lag with tau_act &lt; 4 h/ceil(h/h_max) settles; a step needing more than 1000000 sub-steps is refused (> 0)" causality="parameter" variability="fixed" initial="exact" unit="s" start="0.001"/>
    <Float64 name="x0" valueReference="22" description="Initial position x (east)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0"/>
    <Float64 name="y0" valueReference="23" description="Initial position y (north)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0"/>
    <Float64 name="z0" valueReference="24" description="Initial position z (up)" causality="parameter" variability="fixed" initial="exact" unit="m" start="0"/>
    <Float64 name="vx0" valueReference="25" description="Initial velocity x, inertial" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0"/>
    <Float64 name="vy0" valueReference="26" description="Initial velocity y, inertial" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0"/>
    <Float64 name="vz0" valueReference="27" description="Initial velocity z, inertial" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0"/>
    <Float64 name="qw0" valueReference="28" description="Initial attitude quaternion, scalar part (body to inertial; normalised at initialisation)" causality="parameter" variability="fixed" initial="exact" start="1"/>
    <Float64 name="qx0" valueReference="29" description="Initial attitude quaternion, x part" causality="parameter" variability="fixed" initial="exact" start="0"/>
    <Float64 name="qy0" valueReference="30" description="Initial attitude quaternion, y part" causality="parameter" variability="fixed" initial="exact" start="0"/>
    <Float64 name="qz0" valueReference="31" description="Initial attitude quaternion, z part" causality="parameter" variability="fixed" initial="exact" start="0"/>
    <Float64 name="wx0" valueReference="32" description="Initial body rate about body x" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="0"/>
    <Float64 name="wy0" valueReference="33" description="Initial body rate about body y" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="0"/>
    <Float64 name="wz0" valueReference="34" description="Initial body rate about body z" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="0"/>
    <Float64 name="thrust0" valueReference="35" description="Initial applied thrust (actuator state); the initial applied torques are 0" causality="parameter" variability="fixed" initial="exact" unit="N" start="0"/>
    <Float64 name="x" valueReference="40" description="Position x (east), inertial ENU" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="y" valueReference="41" description="Position y (north)" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="z" valueReference="42" description="Position z (up)" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="vx" valueReference="43" description="Velocity x, inertial" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="vy" valueReference="44" description="Velocity y, inertial" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="vz" valueReference="45" description="Velocity z, inertial" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="qw" valueReference="46" description="Attitude quaternion body to inertial, scalar part (unit norm)" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="qx" valueReference="47" description="Attitude quaternion, x part" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="qy" valueReference="48" description="Attitude quaternion, y part" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="qz" valueReference="49" description="Attitude quaternion, z part" causality="output" variability="continuous" initial="calculated"/>
    <Float64 name="roll" valueReference="50" description="Roll angle, ZYX Euler (yaw, pitch, roll) of the attitude" causality="output" variability="continuous" initial="calculated" unit="rad"/>
    <Float64 name="pitch" valueReference="51" description="Pitch angle, ZYX Euler (yaw, pitch, roll), in [-pi/2, pi/2]" causality="output" variability="continuous" initial="calculated" unit="rad"/>
    <Float64 name="yaw" valueReference="52" description="Yaw angle, ZYX Euler (yaw, pitch, roll), about inertial z from east" causality="output" variability="continuous" initial="calculated" unit="rad"/>
    <Float64 name="wx" valueReference="53" description="Body rate about body x (forward)" causality="output" variability="continuous" initial="calculated" unit="rad/s"/>
    <Float64 name="wy" valueReference="54" description="Body rate about body y (left)" causality="output" variability="continuous" initial="calculated" unit="rad/s"/>
    <Float64 name="wz" valueReference="55" description="Body rate about body z (up)" causality="output" variability="continuous" initial="calculated" unit="rad/s"/>
    <Float64 name="thrust" valueReference="56" description="Applied collective thrust (after saturation and lag)" causality="output" variability="continuous" initial="calculated" unit="N"/>
    <Float64 name="torque_x" valueReference="57" description="Applied body torque about x (after saturation and lag)" causality="output" variability="continuous" initial="calculated" unit="N.m"/>
    <Float64 name="torque_y" valueReference="58" description="Applied body torque about y (after saturation and lag)" causality="output" variability="continuous" initial="calculated" unit="N.m"/>
    <Float64 name="torque_z" valueReference="59" description="Applied body torque about z (after saturation and lag)" causality="output" variability="continuous" initial="calculated" unit="N.m"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="40" dependencies=""/>
    <Output valueReference="41" dependencies=""/>
    <Output valueReference="42" dependencies=""/>
    <Output valueReference="43" dependencies=""/>
    <Output valueReference="44" dependencies=""/>
    <Output valueReference="45" dependencies=""/>
    <Output valueReference="46" dependencies=""/>
    <Output valueReference="47" dependencies=""/>
    <Output valueReference="48" dependencies=""/>
    <Output valueReference="49" dependencies=""/>
    <Output valueReference="50" dependencies=""/>
    <Output valueReference="51" dependencies=""/>
    <Output valueReference="52" dependencies=""/>
    <Output valueReference="53" dependencies=""/>
    <Output valueReference="54" dependencies=""/>
    <Output valueReference="55" dependencies=""/>
    <Output valueReference="56" dependencies=""/>
    <Output valueReference="57" dependencies=""/>
    <Output valueReference="58" dependencies=""/>
    <Output valueReference="59" dependencies=""/>
    <InitialUnknown valueReference="40"/>
    <InitialUnknown valueReference="41"/>
    <InitialUnknown valueReference="42"/>
    <InitialUnknown valueReference="43"/>
    <InitialUnknown valueReference="44"/>
    <InitialUnknown valueReference="45"/>
    <InitialUnknown valueReference="46"/>
    <InitialUnknown valueReference="47"/>
    <InitialUnknown valueReference="48"/>
    <InitialUnknown valueReference="49"/>
    <InitialUnknown valueReference="50"/>
    <InitialUnknown valueReference="51"/>
    <InitialUnknown valueReference="52"/>
    <InitialUnknown valueReference="53"/>
    <InitialUnknown valueReference="54"/>
    <InitialUnknown valueReference="55"/>
    <InitialUnknown valueReference="56"/>
    <InitialUnknown valueReference="57"/>
    <InitialUnknown valueReference="58"/>
    <InitialUnknown valueReference="59"/>
  </ModelStructure>
</fmiModelDescription>
