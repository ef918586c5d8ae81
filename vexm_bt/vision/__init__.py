"""The visual stream and what it draws: detections, segmentation, relations, mental maps.

Modules, one job each; ``mental_map`` renders what the robot knows about its view as the
small colour image the visual-search policy reads (Puja et al., Sec. V).
"""
