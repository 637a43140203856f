name: paper_occlusion
description: >-
  The paper's occluded intersection (section IV-C, Fig. 6) at QCar scale (1/10): two one-way roads,
  northbound S->N and eastbound W->E, one 0.35 m lane each centred on its axis, 15 m arms, straight
  through only (paper_occlusion.con.xml), so every crossing encounter is a perpendicular crossing at
  the junction centre. One building fills the south-west corner between the two approaches: inner
  corner at (-1.175, -1.175), i.e. 1.0 m back from both road edges, out to the arms' ends at -15 m,
  so no sight line passes around it; the other corners stay empty (the paper's figure shows one
  building; nothing else hides either car). With a car's centre on each approach, a and b metres from
  the junction centre, the centre-to-centre sight line is blocked exactly while a > c, b > c and
  1/a + 1/b < 1/c (c = 1.175 m): always while both are farther than 2c = 2.35 m, so the cars see
  each other only in the last ~0.9 s before a collision (median; quartiles 0.7-1.1 s at the
  sampler's ~2.7 m/s approach speeds), against the whole approach without the building. A 0.1-0.2 m
  setback would clear the view only ~0.3 s (two frames) before impact. Use it with
  scenario.encounters [crossing]: the sampler's default also draws rear-end runs on one road, which
  the building never hides (studies/paper_occlusion.yaml does).
scale: 0.1
