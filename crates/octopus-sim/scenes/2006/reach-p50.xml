<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by 50 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='-0.3173 0.852' mass='1' />
    <lower velocity='0 0' position='0.3973 0.148' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='0.3803 1.559' mass='0.9900990099' />
    <lower velocity='0 0' position='1.1014 0.8626' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.0844 2.2736' mass='0.9803921569' />
    <lower velocity='0 0' position='1.7914 1.576' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.7808 2.9947' mass='0.9708737864' />
    <lower velocity='0 0' position='2.4954 2.2906' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.4785 3.7016' mass='0.9615384615' />
    <lower velocity='0 0' position='3.1918 3.0116' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.1749 4.4227' mass='0.9523809524' />
    <lower velocity='0 0' position='3.8959 3.7263' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.8789 5.1373' mass='0.8433962264' />
    <lower velocity='0 0' position='4.5936 4.4332' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.583 5.8519' mass='0.8345794393' />
    <lower velocity='0 0' position='5.29 5.1543' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.273 6.5653' mass='0.8259259259' />
    <lower velocity='0 0' position='5.994 5.8689' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.9771 7.2799' mass='0.8174311927' />
    <lower velocity='0 0' position='6.6917 6.5759' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.6735 8.001' mass='0.7090909091' />
    <lower velocity='0 0' position='7.3881 7.2969' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
