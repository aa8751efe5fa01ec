%
O0100 (MC5: A SLOT ALONG X BELOW Z0, THEN PECK DRILLING WITH G83)
(paper A workpiece: entry edge at X0 and top face at Z0 of G54)
(T1/H1 = the paper's cutter: 3 teeth, r = 25 mm; T2/H2 = an 8 mm drill)
N10 G21 G17 G40 G49 G80 G90 G94 G54
N20 T1 M6
N30 S800 M3
N40 G43 H1 G0 X-40 Y20 Z5
N50 G1 Z-3 F300 (plunge in the air, left of the entry edge)
N60 X150 F120 (the slot: a straight cut along x below z = 0)
N70 G0 Z50
N80 T2 M6
N90 S1500 M3 M8
N100 G43 H2 G0 X40 Y60 Z10
N110 G98 G83 X40 Y60 Z-20 R2 Q5 F90 (peck drilling, 5 mm pecks)
N120 X80
N130 G80
N140 G0 Z50 M9
N150 M5
N160 G91 G28 Z0
N170 G90
N180 M30
%
