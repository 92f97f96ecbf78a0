<?xml version="1.0" encoding="UTF-8"?>

<!-- the food scene of the 2006 settings.xml (scripts/gen_xml_scenes.py) -->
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

<foodTask timeLimit="1000" stepReward="-0.01">
    <mouth x="5" y="3.5" width="2" height="2" />
    <food velocity="0 0" position="5 3" mass="1" reward="5" />
    <food velocity="0 0" position="6 3" mass="2" reward="7" />
</foodTask>

<arm>
  <nodePair>
    <upper velocity='0 0' position='0 1' mass='1' />
    <lower velocity='0 0' position='0 0' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1 1' mass='0.9900990099' />
    <lower velocity='0 0' position='1 0' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2 1' mass='0.9803921569' />
    <lower velocity='0 0' position='2 0' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3 1' mass='0.9708737864' />
    <lower velocity='0 0' position='3 0' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4 1' mass='0.9615384615' />
    <lower velocity='0 0' position='4 0' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5 1' mass='0.9523809524' />
    <lower velocity='0 0' position='5 0' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6 1' mass='0.8433962264' />
    <lower velocity='0 0' position='6 0' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7 1' mass='0.8345794393' />
    <lower velocity='0 0' position='7 0' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='8 1' mass='0.8259259259' />
    <lower velocity='0 0' position='8 0' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='9 1' mass='0.8174311927' />
    <lower velocity='0 0' position='9 0' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='10 1' mass='0.7090909091' />
    <lower velocity='0 0' position='10 0' mass='0.7090909091' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='11 1' mass='0.7009009009' />
    <lower velocity='0 0' position='11 0' mass='0.7009009009' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='12 1' mass='0.7928571429' />
    <lower velocity='0 0' position='12 0' mass='0.7928571429' />
  </nodePair>
</arm>

</environment>
</config>
