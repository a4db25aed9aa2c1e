"""The RSS 2017 paper's 2D cut-and-paste method (paste) and its comparison with the 3D compositor
(compare: metrics, datasets per method and the HTML report)."""
