<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by 40 degrees about its base centre (scripts/gen_xml_scenes.py) -->
<config>

<constants>
    <frictionTangential>0.2</frictionTangential>
    <frictionPerpendicular>1</frictionPerpendicular>
    <pressure>10</pressure>
    <gravity>0.01</gravity>
    <surfaceLevel>5</surfaceLevel>
    <buoyancy>0.08</buoyancy>
    <muscleActive>0.1</muscleActive>
    <musclePassive>0.05</musclePassive>
    <muscleNormalizedMinLength>0.4</muscleNormalizedMinLength>
    <muscleDamping>-0.3</muscleDamping>
    <repulsionConstant>0.04</repulsionConstant>
    <repulsionPower>2.3</repulsionPower>
    <repulsionThreshold>0.7</repulsionThreshold>
</constants>

<environment>

<targetTask timeLimit="1000" stepReward="-0.01">
    <target position="9 -1" reward="10" />
</targetTask>

<arm>
  <nodePair>
    <upper velocity='0 0' position='-0.2508 0.9087' mass='1' />
    <lower velocity='0 0' position='0.3308 0.0913' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='0.5591 1.4838' mass='0.9900990099' />
    <lower velocity='0 0' position='1.1482 0.6728' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.3765 2.0653' mass='0.9803921569' />
    <lower velocity='0 0' position='1.9516 1.2555' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.1876 2.6545' mass='0.9708737864' />
    <lower velocity='0 0' position='2.7691 1.837' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.9974 3.2296' mass='0.9615384615' />
    <lower velocity='0 0' position='3.5801 2.4262' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.8084 3.8187' mass='0.9523809524' />
    <lower velocity='0 0' position='4.3976 3.0077' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.6259 4.4002' mass='0.8433962264' />
    <lower velocity='0 0' position='5.2074 3.5828' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.4433 4.9817' mass='0.8345794393' />
    <lower velocity='0 0' position='6.0184 4.1719' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.2467 5.5645' mass='0.8259259259' />
    <lower velocity='0 0' position='6.8359 4.7534' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.0642 6.146' mass='0.8174311927' />
    <lower velocity='0 0' position='7.6457 5.3285' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.8752 6.7351' mass='0.7090909091' />
    <lower velocity='0 0' position='8.4567 5.9177' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
