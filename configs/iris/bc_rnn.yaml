algo:
  horizon: 10             # training windows; memory cleared every `horizon` steps at test time
  actor:
    lstm_hidden: 400
    lstm_layers: 2
    lr: 1.0e-4
