<?xml version="1.0" encoding="UTF-8"?>
<additional>
    <poly id="bldg_SE" type="building" color="180,160,140" fill="1" layer="1" shape="1.10,-5.10 5.10,-5.10 5.10,-1.10 1.10,-1.10"/>
</additional>
