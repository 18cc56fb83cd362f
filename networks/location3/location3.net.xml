<?xml version="1.0" encoding="UTF-8"?>

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.5000" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.0000,0.0000" convBoundary="-1600.0000,-23.2100,2020.0000,-21.2500" origBoundary="-1600.0000,-23.2100,2020.0000,-21.2500" projParameter="!"/>

    <edge id="d1" from="u0" to="u1" priority="10">
        <lane id="d1_0" index="0" speed="39.0000" length="2320.0000" width="3.7500" shape="2020.0000,-11.8750 -300.0000,-11.8750"/>
        <lane id="d1_1" index="1" speed="39.0000" length="2320.0000" width="3.7500" shape="2020.0000,-15.6250 -300.0000,-15.6250"/>
        <lane id="d1_2" index="2" speed="39.0000" length="2320.0000" width="3.7500" shape="2020.0000,-19.3750 -300.0000,-19.3750"/>
    </edge>
    <edge id="d2" from="l0" to="l1" priority="10">
        <lane id="d2_0" index="0" speed="39.0000" length="2320.0000" width="3.7500" shape="-1600.0000,-32.5850 720.0000,-32.5850"/>
        <lane id="d2_1" index="1" speed="39.0000" length="2320.0000" width="3.7500" shape="-1600.0000,-28.8350 720.0000,-28.8350"/>
        <lane id="d2_2" index="2" speed="39.0000" length="2320.0000" width="3.7500" shape="-1600.0000,-25.0850 720.0000,-25.0850"/>
    </edge>

    <junction id="l0" type="dead_end" x="-1600.0000" y="-23.2100" incLanes="" intLanes="" shape="-1600.0000,-23.2100 -1600.0000,-34.4600"/>
    <junction id="l1" type="dead_end" x="720.0000" y="-23.2100" incLanes="d2_0 d2_1 d2_2" intLanes="" shape="720.0000,-34.4600 720.0000,-23.2100"/>
    <junction id="u0" type="dead_end" x="2020.0000" y="-21.2500" incLanes="" intLanes="" shape="2020.0000,-21.2500 2020.0000,-10.0000"/>
    <junction id="u1" type="dead_end" x="-300.0000" y="-21.2500" incLanes="d1_0 d1_1 d1_2" intLanes="" shape="-300.0000,-10.0000 -300.0000,-21.2500"/>

</net>
