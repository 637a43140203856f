name: straight
description: >-
  Straight two-lane road at QCar scale (1/10), 40 m long, both 0.35 m lanes running east, for
  rear-end and following encounters. A parked-van-like block stands beside the road.
scale: 0.1
