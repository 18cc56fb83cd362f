<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.5000" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.0000,0.0000" convBoundary="-1600.0000,-27.6800,2020.0000,-22.0000" origBoundary="-1600.0000,-27.6800,2020.0000,-22.0000" projParameter="!"/>

    <edge id="d1" from="u0" to="u1" priority="10">
        <lane id="d1_0" index="0" speed="35.0000" length="2320.0000" width="4.0000" shape="2020.0000,-12.0000 -300.0000,-12.0000"/>
        <lane id="d1_1" index="1" speed="35.0000" length="2320.0000" width="4.0000" shape="2020.0000,-16.0000 -300.0000,-16.0000"/>
        <lane id="d1_2" index="2" speed="35.0000" length="2320.0000" width="4.0000" shape="2020.0000,-20.0000 -300.0000,-20.0000"/>
    </edge>
    <edge id="d2" from="l0" to="l1" priority="10">
        <lane id="d2_0" index="0" speed="35.0000" length="2320.0000" width="4.0000" shape="-1600.0000,-37.6800 720.0000,-37.6800"/>
        <lane id="d2_1" index="1" speed="35.0000" length="2320.0000" width="4.0000" shape="-1600.0000,-33.6800 720.0000,-33.6800"/>
        <lane id="d2_2" index="2" speed="35.0000" length="2320.0000" width="4.0000" shape="-1600.0000,-29.6800 720.0000,-29.6800"/>
    </edge>

    <junction id="l0" type="dead_end" x="-1600.0000" y="-27.6800" incLanes="" intLanes="" shape="-1600.0000,-27.6800 -1600.0000,-39.6800"/>
    <junction id="l1" type="dead_end" x="720.0000" y="-27.6800" incLanes="d2_0 d2_1 d2_2" intLanes="" shape="720.0000,-39.6800 720.0000,-27.6800"/>
    <junction id="u0" type="dead_end" x="2020.0000" y="-22.0000" incLanes="" intLanes="" shape="2020.0000,-22.0000 2020.0000,-10.0000"/>
    <junction id="u1" type="dead_end" x="-300.0000" y="-22.0000" incLanes="d1_0 d1_1 d1_2" intLanes="" shape="-300.0000,-10.0000 -300.0000,-22.0000"/>

</net>
