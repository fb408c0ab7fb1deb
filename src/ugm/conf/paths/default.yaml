# Where things go. Relative paths are taken from the directory ugm-train is started in.
root_dir: ${oc.env:UGM_ROOT,.}
data_dir: ${paths.root_dir}/data        # generated garments and self-play shards (a cache)
output_dir: ${paths.root_dir}/outputs   # one directory per run: config, logs, checkpoints, pictures
