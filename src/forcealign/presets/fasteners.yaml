# Fastener presets for `forcealign fit --fastener NAME` (forcealign.pipeline.fasteners):
# each is a set of forcealign.scenario.FastenerConfig fields; the rest keep their defaults.
#
# Heads: ISO 4017 (hexagon head screws, product grades A and B): across flats s (max = the
# nominal size) and head height k (nominal). Across flats may be up to 0.27 mm under s for
# these sizes (s min 12.73, 15.73, 17.73 mm), which is presets/perturbations.yaml's
# head-tolerance. Sockets: the paper's 1.5 mm of play over the head, and for the paper's
# head a standard socket beside it. A standard socket opens only a few tenths of a
# millimetre over its head and has an entry chamfer. ISO 691's opening tolerances were not
# found here; the standard sockets assume 0.3 mm of play over a full-size head (the issue's
# "a few tenths"; with the head's own 0.27 mm under-size up to 0.57 mm) and a 1 mm 45 degree
# chamfer, both assumptions. Chamfered sockets run at a 10 ms step or less (the scan
# scenario's; scenario.CHAMFER_MAX_TIME_STEP). Socket depth keeps the paper's two thirds of
# the head height, so a seated socket rests on the head top.
fasteners:
  paper-9/16:
    description: the paper's 9/16 in hex head (14.3 mm across flats, 6 mm high) in its 15.8 mm socket
    fastener: {}
  paper-9/16-standard:
    description: the paper's 9/16 in head in a standard socket (assumed 0.3 mm of play, 14.6 mm, and a 1 mm entry chamfer)
    fastener: {socket_across_flats: 0.0146, socket_chamfer: 0.001}
  paper-9/16-standard-sharp:
    description: the paper's 9/16 in head in the standard socket without its chamfer (what the chamfer buys)
    fastener: {socket_across_flats: 0.0146}
  M8:
    description: ISO 4017 M8 hex head (s 13 mm, k 5.3 mm), socket with the paper's 1.5 mm of play
    fastener: {head_across_flats: 0.013, head_height: 0.0053, socket_across_flats: 0.0145, socket_depth: 0.0035, shank_diameter: 0.008}
  M10:
    description: ISO 4017 M10 hex head (s 16 mm, k 6.4 mm), socket with the paper's 1.5 mm of play
    fastener: {head_across_flats: 0.016, head_height: 0.0064, socket_across_flats: 0.0175, socket_depth: 0.0043, shank_diameter: 0.010}
  M12:
    description: ISO 4017 M12 hex head (s 18 mm, k 7.5 mm), socket with the paper's 1.5 mm of play
    fastener: {head_across_flats: 0.018, head_height: 0.0075, socket_across_flats: 0.0195, socket_depth: 0.005, shank_diameter: 0.012}
