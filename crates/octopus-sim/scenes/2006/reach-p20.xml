<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by 20 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='-0.0934 0.9835' mass='1' />
    <lower velocity='0 0' position='0.1734 0.0165' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='0.8642 1.247' mass='0.9900990099' />
    <lower velocity='0 0' position='1.1405 0.2833' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.8313 1.5138' mass='0.9803921569' />
    <lower velocity='0 0' position='2.0947 0.5561' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.7949 1.79' mass='0.9708737864' />
    <lower velocity='0 0' position='3.0618 0.823' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.7526 2.0535' mass='0.9615384615' />
    <lower velocity='0 0' position='4.0254 1.0992' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.7162 2.3297' mass='0.9523809524' />
    <lower velocity='0 0' position='4.9925 1.3661' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.6833 2.5965' mass='0.8433962264' />
    <lower velocity='0 0' position='5.9501 1.6295' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.6503 2.8634' mass='0.8345794393' />
    <lower velocity='0 0' position='6.9137 1.9057' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='7.6046 3.1362' mass='0.8259259259' />
    <lower velocity='0 0' position='7.8808 2.1726' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='8.5716 3.4031' mass='0.8174311927' />
    <lower velocity='0 0' position='8.8385 2.436' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='9.5352 3.6793' mass='0.7090909091' />
    <lower velocity='0 0' position='9.8021 2.7122' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
