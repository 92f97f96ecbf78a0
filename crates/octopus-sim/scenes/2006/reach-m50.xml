<?xml version="1.0" encoding="UTF-8"?>

<!-- target-example.xml with the arm turned by -50 degrees about its base centre (scripts/gen_xml_scenes.py) -->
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
    <upper velocity='0 0' position='0.4487 0.7908' mass='1' />
    <lower velocity='0 0' position='-0.3687 0.2092' mass='1' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.0238 -0.0191' mass='0.9900990099' />
    <lower velocity='0 0' position='0.2128 -0.6082' mass='0.9900990099' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='1.6053 -0.8365' mass='0.9803921569' />
    <lower velocity='0 0' position='0.7955 -1.4116' mass='0.9803921569' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.1945 -1.6476' mass='0.9708737864' />
    <lower velocity='0 0' position='1.377 -2.2291' mass='0.9708737864' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='2.7696 -2.4574' mass='0.9615384615' />
    <lower velocity='0 0' position='1.9662 -3.0401' mass='0.9615384615' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.3587 -3.2684' mass='0.9523809524' />
    <lower velocity='0 0' position='2.5477 -3.8576' mass='0.9523809524' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='3.9402 -4.0859' mass='0.8433962264' />
    <lower velocity='0 0' position='3.1228 -4.6674' mass='0.8433962264' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='4.5217 -4.9033' mass='0.8345794393' />
    <lower velocity='0 0' position='3.7119 -5.4784' mass='0.8345794393' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.1045 -5.7067' mass='0.8259259259' />
    <lower velocity='0 0' position='4.2934 -6.2959' mass='0.8259259259' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='5.686 -6.5242' mass='0.8174311927' />
    <lower velocity='0 0' position='4.8685 -7.1057' mass='0.8174311927' />
  </nodePair>
  <nodePair>
    <upper velocity='0 0' position='6.2751 -7.3352' mass='0.7090909091' />
    <lower velocity='0 0' position='5.4577 -7.9167' mass='0.7090909091' />
  </nodePair>
</arm>

</environment>
</config>
