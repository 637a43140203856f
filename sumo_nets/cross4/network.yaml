name: cross4
description: >-
  Four-way priority intersection at QCar scale (1/10): one 0.35 m lane per direction, 15 m arms
  (4 s at 3.75 m/s), the north-south road has priority. A 4 m building block stands at each corner,
  0.75 m back from the road edge, so approaching vehicles hide each other until close to the junction.
scale: 0.1
