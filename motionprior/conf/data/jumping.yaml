# @package data
# Held-out clips of category 'jumping', reconstructed under the '${data.db}' database:
#   self  = a prior fit on the other jumping clips; whole = on every other clip of the catalog.
category: jumping
db: self
root: ${mp_data_root:}   # $MOTIONPRIOR_DATA, else ~/.local/share/motionprior/data
catalog: null          # null: ${data.root}/catalog.csv
fps: 120               # the paper's rate; every clip is resampled to it
train_stride: 4        # every 4th window of a clip trains the prior (120 Hz is redundant)
max_windows: 60000     # cap on training windows per fit (random subset)
limit: null            # motionprior-fit: only the first N clips of the selection (a quick try)
