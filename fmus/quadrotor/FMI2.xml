<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Quadrotor"
  guid="{8c5e0f2a-4b1d-4e7a-9a36-2f0c7d1b5e93}"
  description="Quadrotor rigid-body plant (ENU/FLU, quaternion attitude, first-order actuator lag, linear and quadratic drag), RK4 integration"
  generationTool="fsigc (hand-written C)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">
  <CoSimulation
    modelIdentifier="Quadrotor"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true">
    <SourceFiles>
      <File name="model.c"/>
      <File name="cosimulation.c"/>
      <File name="fmi2Functions.c"/>
    </SourceFiles>
  </CoSimulation>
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
    <!-- index 1 -->
    <ScalarVariable name="thrust_cmd" valueReference="1" description="Collective thrust command along body +z (saturated to [thrust_min, thrust_max], then lagged by tau_act)" causality="input" variability="continuous">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="torque_cmd_x" valueReference="2" description="Body torque command about body x (forward), saturated to +-torque_max, lagged by tau_act" causality="input" variability="continuous">
      <Real unit="N.m" start="0"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="torque_cmd_y" valueReference="3" description="Body torque command about body y (left), saturated to +-torque_max, lagged by tau_act" causality="input" variability="continuous">
      <Real unit="N.m" start="0"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="torque_cmd_z" valueReference="4" description="Body torque command about body z (up), saturated to +-torque_max, lagged by tau_act" causality="input" variability="continuous">
      <Real unit="N.m" start="0"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="a_ext_x" valueReference="5" description="External acceleration along inertial x (east), e.g. wind or noise disturbance" causality="input" variability="continuous">
      <Real unit="m/s2" start="0"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="a_ext_y" valueReference="6" description="External acceleration along inertial y (north)" causality="input" variability="continuous">
      <Real unit="m/s2" start="0"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="a_ext_z" valueReference="7" description="External acceleration along inertial z (up)" causality="input" variability="continuous">
      <Real unit="m/s2" start="0"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="mass" valueReference="10" description="Vehicle mass (> 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" start="2.5"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="Jxx" valueReference="11" description="Principal moment of inertia about body x (> 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg.m2" start="0.1"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="Jyy" valueReference="12" description="Principal moment of inertia about body y (> 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg.m2" start="0.1"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="Jzz" valueReference="13" description="Principal moment of inertia about body z (> 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg.m2" start="0.2"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="g" valueReference="14" description="Gravitational acceleration, acting along inertial -z (>= 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s2" start="9.81"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="drag_lin" valueReference="15" description="Linear drag coefficient c1: force -c1 v (>= 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.s/m" start="0.05"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="drag_quad" valueReference="16" description="Quadratic drag coefficient c2: force -c2 |v| v (>= 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.s2/m2" start="0.01"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="tau_act" valueReference="17" description="Actuator time constant of the first-order lag on thrust and torques, solved exactly over each communication step (>= 0; 0 = no lag)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="s" start="0.015"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="thrust_min" valueReference="18" description="Lower thrust limit (&lt;= thrust_max)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="thrust_max" valueReference="19" description="Upper thrust limit" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="60"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="torque_max" valueReference="20" description="Torque limit, symmetric on each body axis (>= 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m" start="2"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="h_max" valueReference="21" description="Largest internal RK4 step of the rigid body; a communication step h is split into ceil(h/h_max) equal sub-steps, preceded by shorter ones while a lag with tau_act &lt; 4 h/ceil(h/h_max) settles; a step needing more than 1000000 sub-steps is refused (> 0)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="s" start="0.001"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="x0" valueReference="22" description="Initial position x (east)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="y0" valueReference="23" description="Initial position y (north)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="z0" valueReference="24" description="Initial position z (up)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="vx0" valueReference="25" description="Initial velocity x, inertial" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="vy0" valueReference="26" description="Initial velocity y, inertial" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="vz0" valueReference="27" description="Initial velocity z, inertial" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="qw0" valueReference="28" description="Initial attitude quaternion, scalar part (body to inertial; normalised at initialisation)" causality="parameter" variability="fixed" initial="exact">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="qx0" valueReference="29" description="Initial attitude quaternion, x part" causality="parameter" variability="fixed" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="qy0" valueReference="30" description="Initial attitude quaternion, y part" causality="parameter" variability="fixed" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="qz0" valueReference="31" description="Initial attitude quaternion, z part" causality="parameter" variability="fixed" initial="exact">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="wx0" valueReference="32" description="Initial body rate about body x" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="0"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="wy0" valueReference="33" description="Initial body rate about body y" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="0"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="wz0" valueReference="34" description="Initial body rate about body z" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="0"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="thrust0" valueReference="35" description="Initial applied thrust (actuator state); the initial applied torques are 0" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="x" valueReference="40" description="Position x (east), inertial ENU" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="y" valueReference="41" description="Position y (north)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="z" valueReference="42" description="Position z (up)" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="vx" valueReference="43" description="Velocity x, inertial" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="vy" valueReference="44" description="Velocity y, inertial" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="vz" valueReference="45" description="Velocity z, inertial" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="qw" valueReference="46" description="Attitude quaternion body to inertial, scalar part (unit norm)" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="qx" valueReference="47" description="Attitude quaternion, x part" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="qy" valueReference="48" description="Attitude quaternion, y part" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <!-- index 43 -->
    <ScalarVariable name="qz" valueReference="49" description="Attitude quaternion, z part" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <!-- index 44 -->
    <ScalarVariable name="roll" valueReference="50" description="Roll angle, ZYX Euler (yaw, pitch, roll) of the attitude" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 45 -->
    <ScalarVariable name="pitch" valueReference="51" description="Pitch angle, ZYX Euler (yaw, pitch, roll), in [-pi/2, pi/2]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 46 -->
    <ScalarVariable name="yaw" valueReference="52" description="Yaw angle, ZYX Euler (yaw, pitch, roll), about inertial z from east" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 47 -->
    <ScalarVariable name="wx" valueReference="53" description="Body rate about body x (forward)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 48 -->
    <ScalarVariable name="wy" valueReference="54" description="Body rate about body y (left)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 49 -->
    <ScalarVariable name="wz" valueReference="55" description="Body rate about body z (up)" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 50 -->
    <ScalarVariable name="thrust" valueReference="56" description="Applied collective thrust (after saturation and lag)" causality="output" variability="continuous" initial="calculated">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- index 51 -->
    <ScalarVariable name="torque_x" valueReference="57" description="Applied body torque about x (after saturation and lag)" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 52 -->
    <ScalarVariable name="torque_y" valueReference="58" description="Applied body torque about y (after saturation and lag)" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- index 53 -->
    <ScalarVariable name="torque_z" valueReference="59" description="Applied body torque about z (after saturation and lag)" causality="output" variability="continuous" initial="calculated">
      <Real unit="N.m"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="34" dependencies=""/>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="37" dependencies=""/>
      <Unknown index="38" dependencies=""/>
      <Unknown index="39" dependencies=""/>
      <Unknown index="40" dependencies=""/>
      <Unknown index="41" dependencies=""/>
      <Unknown index="42" dependencies=""/>
      <Unknown index="43" dependencies=""/>
      <Unknown index="44" dependencies=""/>
      <Unknown index="45" dependencies=""/>
      <Unknown index="46" dependencies=""/>
      <Unknown index="47" dependencies=""/>
      <Unknown index="48" dependencies=""/>
      <Unknown index="49" dependencies=""/>
      <Unknown index="50" dependencies=""/>
      <Unknown index="51" dependencies=""/>
      <Unknown index="52" dependencies=""/>
      <Unknown index="53" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="34"/>
      <Unknown index="35"/>
      <Unknown index="36"/>
      <Unknown index="37"/>
      <Unknown index="38"/>
      <Unknown index="39"/>
      <Unknown index="40"/>
      <Unknown index="41"/>
      <Unknown index="42"/>
      <Unknown index="43"/>
      <Unknown index="44"/>
      <Unknown index="45"/>
      <Unknown index="46"/>
      <Unknown index="47"/>
      <Unknown index="48"/>
      <Unknown index="49"/>
      <Unknown index="50"/>
      <Unknown index="51"/>
      <Unknown index="52"/>
      <Unknown index="53"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
