name: tjunction
description: >-
  T-junction at QCar scale (1/10): an east-west main road with priority and a minor road from the
  south, one 0.35 m lane per direction, 15 m arms. One building stands on the south-east corner.
scale: 0.1
