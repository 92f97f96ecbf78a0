<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by 0 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='0.08 1' mass='1' />
    <lower velocity='0 0' position='0 0' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.07 0.92' mass='0.9900990099' />
    <lower velocity='0 0' position='1 -0.08' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.07 0.84' mass='0.9803921569' />
    <lower velocity='0 0' position='1.99 -0.15' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.07 0.77' mass='0.9708737864' />
    <lower velocity='0 0' position='2.99 -0.23' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.06 0.69' mass='0.9615384615' />
    <lower velocity='0 0' position='3.99 -0.3' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.06 0.62' mass='0.9523809524' />
    <lower velocity='0 0' position='4.99 -0.38' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.06 0.54' mass='0.8433962264' />
    <lower velocity='0 0' position='5.98 -0.46' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.06 0.46' mass='0.8345794393' />
    <lower velocity='0 0' position='6.98 -0.53' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='8.05 0.39' mass='0.8259259259' />
    <lower velocity='0 0' position='7.98 -0.61' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='9.05 0.31' mass='0.8174311927' />
    <lower velocity='0 0' position='8.97 -0.69' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='10.05 0.24' mass='0.7090909091' />
    <lower velocity='0 0' position='9.97 -0.76' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
