<?xml version="1.0" encoding="UTF-8"?>
<!-- Corner buildings of cross4 in source coordinates (netconvert runs with offset normalization off). -->
<additional>
    <poly id="bldg_NE" type="building" color="180,160,140" fill="1" layer="1" shape="1.10,1.10 5.10,1.10 5.10,5.10 1.10,5.10"/>
    <poly id="bldg_NW" type="building" color="180,160,140" fill="1" layer="1" shape="-5.10,1.10 -1.10,1.10 -1.10,5.10 -5.10,5.10"/>
    <poly id="bldg_SW" type="building" color="180,160,140" fill="1" layer="1" shape="-5.10,-5.10 -1.10,-5.10 -1.10,-1.10 -5.10,-1.10"/>
    <poly id="bldg_SE" type="building" color="180,160,140" fill="1" layer="1" shape="1.10,-5.10 5.10,-5.10 5.10,-1.10 1.10,-1.10"/>
</additional>
