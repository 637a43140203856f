<?xml version="1.0" encoding="UTF-8"?>
<additional>
    <poly id="bldg_N" type="building" color="180,160,140" fill="1" layer="1" shape="-4.00,1.20 4.00,1.20 4.00,3.20 -4.00,3.20"/>
</additional>
