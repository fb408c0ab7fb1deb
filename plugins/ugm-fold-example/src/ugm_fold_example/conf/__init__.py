"""The plugin's Hydra configs (package data), found by ugm through the entry-point group
``ugm.conf``: ``task/diagonal.yaml`` makes ``ugm-evaluate task=diagonal`` work."""
