"""Jobs over many images: datasets over many scenes (generate), on local processes or Ray
(engines), and RGB-D sequences (sequence)."""
