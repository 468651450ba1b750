# OGBench paper Table 2 (success %, mean ± std over 8 seeds), from two independent transcriptions
# that agree on every cell (see shared reference FACTS §2.5); for comparison columns only.
pointmaze-medium-navigate: {GCBC: [9, 6], GCIVL: [63, 6], GCIQL: [53, 8], QRL: [82, 5], CRL: [29, 7], HIQL: [79, 5]}
pointmaze-large-navigate: {GCBC: [29, 6], GCIVL: [45, 5], GCIQL: [34, 3], QRL: [86, 9], CRL: [39, 7], HIQL: [58, 5]}
pointmaze-giant-navigate: {GCBC: [1, 2], GCIVL: [0, 0], GCIQL: [0, 0], QRL: [68, 7], CRL: [27, 10], HIQL: [46, 9]}
pointmaze-medium-stitch: {GCBC: [23, 18], GCIVL: [70, 14], GCIQL: [21, 9], QRL: [80, 12], CRL: [0, 1], HIQL: [74, 6]}
pointmaze-large-stitch: {GCBC: [7, 5], GCIVL: [12, 6], GCIQL: [31, 2], QRL: [84, 15], CRL: [0, 0], HIQL: [13, 6]}
pointmaze-giant-stitch: {GCBC: [0, 0], GCIVL: [0, 0], GCIQL: [0, 0], QRL: [50, 8], CRL: [0, 0], HIQL: [0, 0]}
antmaze-medium-navigate: {GCBC: [29, 4], GCIVL: [72, 8], GCIQL: [71, 4], QRL: [88, 3], CRL: [95, 1], HIQL: [96, 1]}
antmaze-large-navigate: {GCBC: [24, 2], GCIVL: [16, 5], GCIQL: [34, 4], QRL: [75, 6], CRL: [83, 4], HIQL: [91, 2]}
antmaze-giant-navigate: {GCBC: [0, 0], GCIVL: [0, 0], GCIQL: [0, 0], QRL: [14, 3], CRL: [16, 3], HIQL: [65, 5]}
antmaze-medium-stitch: {GCBC: [45, 11], GCIVL: [44, 6], GCIQL: [29, 6], QRL: [59, 7], CRL: [53, 6], HIQL: [94, 1]}
antmaze-large-stitch: {GCBC: [3, 3], GCIVL: [18, 2], GCIQL: [7, 2], QRL: [18, 2], CRL: [11, 2], HIQL: [67, 5]}
antmaze-giant-stitch: {GCBC: [0, 0], GCIVL: [0, 0], GCIQL: [0, 0], QRL: [0, 0], CRL: [0, 0], HIQL: [2, 2]}
antmaze-medium-explore: {GCBC: [2, 1], GCIVL: [19, 3], GCIQL: [13, 2], QRL: [1, 1], CRL: [3, 2], HIQL: [37, 10]}
antmaze-large-explore: {GCBC: [0, 0], GCIVL: [10, 3], GCIQL: [0, 0], QRL: [0, 0], CRL: [0, 0], HIQL: [4, 5]}
