<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" limitTurnSpeed="5.5000" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.0000,0.0000" convBoundary="-1600.0000,-25.2500,2020.0000,-21.2500" origBoundary="-1600.0000,-25.2500,2020.0000,-21.2500" projParameter="!"/>

    <edge id="d1a" from="u0" to="u1" priority="10">
        <lane id="d1a_0" index="0" speed="36.1100" length="2070.0000" width="3.7500" shape="2020.0000,-11.8750 -50.0000,-11.8750"/>
        <lane id="d1a_1" index="1" speed="36.1100" length="2070.0000" width="3.7500" shape="2020.0000,-15.6250 -50.0000,-15.6250"/>
        <lane id="d1a_2" index="2" speed="36.1100" length="2070.0000" width="3.7500" shape="2020.0000,-19.3750 -50.0000,-19.3750"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.laneOffset" value="0"/>
        <param key="dncimm.s0" value="0.00"/>
    </edge>
    <edge id="d1b" from="u1" to="u2" priority="10">
        <lane id="d1b_0" index="0" speed="25.0000" length="100.0000" width="3.7500" shape="-50.0000,-11.8750 -150.0000,-11.8750"/>
        <lane id="d1b_1" index="1" speed="25.0000" length="100.0000" width="3.7500" shape="-50.0000,-15.6250 -150.0000,-15.6250"/>
        <lane id="d1b_2" index="2" speed="25.0000" length="100.0000" width="3.7500" shape="-50.0000,-19.3750 -150.0000,-19.3750"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.laneOffset" value="0"/>
        <param key="dncimm.s0" value="2070.00"/>
    </edge>
    <edge id="d1c" from="u2" to="u3" priority="10">
        <lane id="d1c_0" index="0" speed="25.0000" length="300.0000" width="3.7500" shape="-150.0000,-15.6250 -450.0000,-15.6250"/>
        <lane id="d1c_1" index="1" speed="25.0000" length="300.0000" width="3.7500" shape="-150.0000,-19.3750 -450.0000,-19.3750"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.laneOffset" value="1"/>
        <param key="dncimm.s0" value="2170.00"/>
    </edge>
    <edge id="d2a" from="l0" to="l1" priority="10">
        <lane id="d2a_0" index="0" speed="36.1100" length="2070.0000" width="3.7500" shape="-1600.0000,-34.6250 470.0000,-34.6250"/>
        <lane id="d2a_1" index="1" speed="36.1100" length="2070.0000" width="3.7500" shape="-1600.0000,-30.8750 470.0000,-30.8750"/>
        <lane id="d2a_2" index="2" speed="36.1100" length="2070.0000" width="3.7500" shape="-1600.0000,-27.1250 470.0000,-27.1250"/>
        <param key="dncimm.carriageway" value="2"/>
        <param key="dncimm.laneOffset" value="0"/>
        <param key="dncimm.s0" value="0.00"/>
    </edge>
    <edge id="d2b" from="l1" to="l2" priority="10">
        <lane id="d2b_0" index="0" speed="25.0000" length="100.0000" width="3.7500" shape="470.0000,-34.6250 570.0000,-34.6250"/>
        <lane id="d2b_1" index="1" speed="25.0000" length="100.0000" width="3.7500" shape="470.0000,-30.8750 570.0000,-30.8750"/>
        <lane id="d2b_2" index="2" speed="25.0000" length="100.0000" width="3.7500" shape="470.0000,-27.1250 570.0000,-27.1250"/>
        <param key="dncimm.carriageway" value="2"/>
        <param key="dncimm.laneOffset" value="0"/>
        <param key="dncimm.s0" value="2070.00"/>
    </edge>
    <edge id="d2c" from="l2" to="l3" priority="10">
        <lane id="d2c_0" index="0" speed="25.0000" length="300.0000" width="3.7500" shape="570.0000,-30.8750 870.0000,-30.8750"/>
        <lane id="d2c_1" index="1" speed="25.0000" length="300.0000" width="3.7500" shape="570.0000,-27.1250 870.0000,-27.1250"/>
        <param key="dncimm.carriageway" value="2"/>
        <param key="dncimm.laneOffset" value="1"/>
        <param key="dncimm.s0" value="2170.00"/>
    </edge>

    <junction id="l0" type="dead_end" x="-1600.0000" y="-25.2500" incLanes="" intLanes="" shape="-1600.0000,-25.2500 -1600.0000,-36.5000"/>
    <junction id="l1" type="priority" x="470.0000" y="-25.2500" incLanes="d2a_0 d2a_1 d2a_2" intLanes="" shape="470.0000,-25.2500 470.0000,-36.5000 470.0000,-25.2500" radius="0.0000">
        <request index="0" response="000" foes="000"/>
        <request index="1" response="000" foes="000"/>
        <request index="2" response="000" foes="000"/>
    </junction>
    <junction id="l2" type="zipper" x="570.0000" y="-25.2500" incLanes="d2b_0 d2b_1 d2b_2" intLanes="" shape="570.0000,-25.2500 570.0000,-36.5000 570.0000,-25.2500" radius="0.0000">
        <request index="0" response="010" foes="010"/>
        <request index="1" response="001" foes="001"/>
        <request index="2" response="000" foes="000"/>
    </junction>
    <junction id="l3" type="dead_end" x="870.0000" y="-25.2500" incLanes="d2c_0 d2c_1" intLanes="" shape="870.0000,-32.7500 870.0000,-25.2500"/>
    <junction id="u0" type="dead_end" x="2020.0000" y="-21.2500" incLanes="" intLanes="" shape="2020.0000,-21.2500 2020.0000,-10.0000"/>
    <junction id="u1" type="priority" x="-50.0000" y="-21.2500" incLanes="d1a_0 d1a_1 d1a_2" intLanes="" shape="-50.0000,-10.0000 -50.0000,-21.2500 -50.0000,-10.0000" radius="0.0000">
        <request index="0" response="000" foes="000"/>
        <request index="1" response="000" foes="000"/>
        <request index="2" response="000" foes="000"/>
    </junction>
    <junction id="u2" type="zipper" x="-150.0000" y="-21.2500" incLanes="d1b_0 d1b_1 d1b_2" intLanes="" shape="-150.0000,-10.0000 -150.0000,-21.2500 -150.0000,-13.7500" radius="0.0000">
        <request index="0" response="010" foes="010"/>
        <request index="1" response="001" foes="001"/>
        <request index="2" response="000" foes="000"/>
    </junction>
    <junction id="u3" type="dead_end" x="-450.0000" y="-21.2500" incLanes="d1c_0 d1c_1" intLanes="" shape="-450.0000,-13.7500 -450.0000,-21.2500"/>

    <connection from="d1a" to="d1b" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="d1a" to="d1b" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from="d1a" to="d1b" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from="d1b" to="d1c" fromLane="0" toLane="0" dir="s" state="Z"/>
    <connection from="d1b" to="d1c" fromLane="1" toLane="0" dir="s" state="Z"/>
    <connection from="d1b" to="d1c" fromLane="2" toLane="1" keepClear="0" dir="s" state="M"/>
    <connection from="d2a" to="d2b" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="d2a" to="d2b" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from="d2a" to="d2b" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from="d2b" to="d2c" fromLane="0" toLane="0" dir="s" state="Z"/>
    <connection from="d2b" to="d2c" fromLane="1" toLane="0" dir="s" state="Z"/>
    <connection from="d2b" to="d2c" fromLane="2" toLane="1" keepClear="0" dir="s" state="M"/>

</net>
