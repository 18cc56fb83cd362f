<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" limitTurnSpeed="5.5000" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.0000,0.0000" convBoundary="-1600.0000,-29.3300,2020.0000,-13.2500" origBoundary="-1600.0000,-29.3300,2020.0000,-13.2500" projParameter="!"/>

    <edge id="d1a" from="u0" to="u1" priority="10">
        <lane id="d1a_0" index="0" speed="35.0000" length="1606.0000" width="3.7500" shape="2020.0000,-15.1250 414.0000,-15.1250"/>
        <lane id="d1a_1" index="1" speed="35.0000" length="1606.0000" width="3.7500" shape="2020.0000,-18.8750 414.0000,-18.8750"/>
        <lane id="d1a_2" index="2" speed="35.0000" length="1606.0000" width="3.7500" shape="2020.0000,-22.6250 414.0000,-22.6250"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.laneOffset" value="1"/>
        <param key="dncimm.s0" value="0.00"/>
    </edge>
    <edge id="d1b" from="u1" to="u2" priority="10">
        <lane id="d1b_0" index="0" speed="35.0000" length="234.0000" width="3.2500" acceleration="1" shape="414.0000,-11.6250 180.0000,-11.6250"/>
        <lane id="d1b_1" index="1" speed="35.0000" length="234.0000" width="3.7500" shape="414.0000,-15.1250 180.0000,-15.1250"/>
        <lane id="d1b_2" index="2" speed="35.0000" length="234.0000" width="3.7500" shape="414.0000,-18.8750 180.0000,-18.8750"/>
        <lane id="d1b_3" index="3" speed="35.0000" length="234.0000" width="3.7500" shape="414.0000,-22.6250 180.0000,-22.6250"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.laneOffset" value="0"/>
        <param key="dncimm.s0" value="1606.00"/>
    </edge>
    <edge id="d1c" from="u2" to="u3" priority="10">
        <lane id="d1c_0" index="0" speed="35.0000" length="480.0000" width="3.7500" shape="180.0000,-15.1250 -300.0000,-15.1250"/>
        <lane id="d1c_1" index="1" speed="35.0000" length="480.0000" width="3.7500" shape="180.0000,-18.8750 -300.0000,-18.8750"/>
        <lane id="d1c_2" index="2" speed="35.0000" length="480.0000" width="3.7500" shape="180.0000,-22.6250 -300.0000,-22.6250"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.laneOffset" value="1"/>
        <param key="dncimm.s0" value="1840.00"/>
    </edge>
    <edge id="d2" from="l0" to="l1" priority="10">
        <lane id="d2_0" index="0" speed="35.0000" length="2320.0000" width="3.7500" shape="-1600.0000,-38.7050 720.0000,-38.7050"/>
        <lane id="d2_1" index="1" speed="35.0000" length="2320.0000" width="3.7500" shape="-1600.0000,-34.9550 720.0000,-34.9550"/>
        <lane id="d2_2" index="2" speed="35.0000" length="2320.0000" width="3.7500" shape="-1600.0000,-31.2050 720.0000,-31.2050"/>
        <param key="dncimm.carriageway" value="2"/>
        <param key="dncimm.laneOffset" value="0"/>
        <param key="dncimm.s0" value="0.00"/>
    </edge>
    <edge id="r1" from="r1s" to="u1" priority="10" length="400.0000" shape="814.0000,-13.2500 414.0000,-13.2500">
        <lane id="r1_0" index="0" speed="27.7800" length="400.0000" width="3.2500" shape="814.0000,-11.6250 414.0000,-11.6250"/>
        <param key="dncimm.carriageway" value="1"/>
        <param key="dncimm.laneOffset" value="0"/>
        <param key="dncimm.ramp" value="1"/>
        <param key="dncimm.s0" value="1206.00"/>
    </edge>

    <junction id="l0" type="dead_end" x="-1600.0000" y="-29.3300" incLanes="" intLanes="" shape="-1600.0000,-29.3300 -1600.0000,-40.5800"/>
    <junction id="l1" type="dead_end" x="720.0000" y="-29.3300" incLanes="d2_0 d2_1 d2_2" intLanes="" shape="720.0000,-40.5800 720.0000,-29.3300"/>
    <junction id="r1s" type="dead_end" x="814.0000" y="-13.2500" incLanes="" intLanes="" shape="814.0000,-13.2500 814.0000,-10.0000"/>
    <junction id="u0" type="dead_end" x="2020.0000" y="-24.5000" incLanes="" intLanes="" shape="2020.0000,-24.5000 2020.0000,-13.2500"/>
    <junction id="u1" type="priority" x="414.0000" y="-24.5000" incLanes="d1a_0 d1a_1 d1a_2 r1_0" intLanes="" shape="414.0000,-10.0000 414.0000,-24.5000 414.0000,-10.0000" radius="0.0000">
        <request index="0" response="0000" foes="0000"/>
        <request index="1" response="0000" foes="0000"/>
        <request index="2" response="0000" foes="0000"/>
        <request index="3" response="0000" foes="0000"/>
    </junction>
    <junction id="u2" type="priority" x="180.0000" y="-24.5000" incLanes="d1b_0 d1b_1 d1b_2 d1b_3" intLanes="" shape="180.0000,-10.0000 180.0000,-24.5000 180.0000,-13.2500" radius="0.0000">
        <request index="0" response="000" foes="000"/>
        <request index="1" response="000" foes="000"/>
        <request index="2" response="000" foes="000"/>
    </junction>
    <junction id="u3" type="dead_end" x="-300.0000" y="-24.5000" incLanes="d1c_0 d1c_1 d1c_2" intLanes="" shape="-300.0000,-13.2500 -300.0000,-24.5000"/>

    <connection from="d1a" to="d1b" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from="d1a" to="d1b" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from="d1a" to="d1b" fromLane="2" toLane="3" dir="s" state="M"/>
    <connection from="d1b" to="d1c" fromLane="1" toLane="0" dir="s" state="M"/>
    <connection from="d1b" to="d1c" fromLane="2" toLane="1" dir="s" state="M"/>
    <connection from="d1b" to="d1c" fromLane="3" toLane="2" dir="s" state="M"/>
    <connection from="r1" to="d1b" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
