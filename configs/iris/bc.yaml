algo:
  horizon: 1              # single transitions
  actor:
    hidden: [1024, 1024]
    lr: 1.0e-4
