<?xml version="1.0" encoding="UTF-8"?>
<!-- The one building of paper_occlusion (source coordinates; netconvert runs with offset normalization
     off): the whole south-west corner between the two approaches, 1.0 m back from both road edges
     (inner corner at -1.175, -1.175; the lanes are 0.35 m wide and centred on the axes), out to the
     arms' ends at -15 m, so no sight line between the approaching cars passes around it. -->
<additional>
    <poly id="bldg_SW" type="building" color="180,160,140" fill="1" layer="1" shape="-15.00,-15.00 -1.175,-15.00 -1.175,-1.175 -15.00,-1.175"/>
</additional>
