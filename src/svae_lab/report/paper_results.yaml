# The paper's published results on its field data (CoRL 2020; means over 10 seeds), read by
# svae_lab.report.paper: Table 1 and appendix A, with the classes in this order.
classes: [normal, row_collision, untraversable_obstacle, traversable_obstacle]
# Table 1: per-class accuracy (%) in class order, the average (%), and kappa (two decimals in
# the paper).
table1:
  mlp: {name: MLP, values: [98.96, 59.04, 4.22, 69.39, 57.90, 0.63]}
  pca_mlr: {name: PCA+MLR, values: [97.87, 78.08, 2.22, 96.84, 68.75, 0.73]}
  vae_mlp: {name: VAE+MLP, values: [98.47, 79.86, 49.89, 87.46, 78.92, 0.81]}
  svae_uni: {name: SVAE (uni), values: [99.47, 80.41, 45.00, 84.91, 77.45, 0.82]}
  svae: {name: SVAE, values: [98.94, 82.19, 58.45, 88.42, 82.00, 0.84]}
# Appendix A: the test-set confusion matrices, % of the actual class; rows predicted,
# columns actual.
appendix_a:
  mlp:
    - [98.96, 26.03, 24.67, 27.54]
    - [0.72, 59.04, 69.67, 3.07]
    - [0.05, 0.00, 4.22, 0.00]
    - [0.28, 14.93, 1.44, 69.39]
  pca_mlr:
    - [97.87, 0.00, 1.11, 0.00]
    - [1.50, 78.08, 81.11, 3.16]
    - [0.25, 2.74, 2.22, 0.00]
    - [0.37, 19.18, 15.56, 96.84]
  vae_mlp:
    - [98.47, 0.00, 1.11, 0.00]
    - [1.07, 79.86, 26.67, 11.84]
    - [0.10, 11.78, 49.89, 0.70]
    - [0.35, 8.36, 22.33, 87.46]
  svae_uni:
    - [99.47, 0.00, 0.00, 0.09]
    - [0.17, 80.41, 44.78, 14.13]
    - [0.18, 6.30, 45.00, 0.88]
    - [0.18, 13.29, 10.22, 84.91]
  svae:
    - [98.94, 0.00, 1.11, 0.00]
    - [0.62, 82.19, 19.56, 11.49]
    - [0.08, 11.92, 58.45, 0.09]
    - [0.36, 5.89, 20.89, 88.42]
