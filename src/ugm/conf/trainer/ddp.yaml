# Lightning DDP over the devices of one host: ugm-train trainer=ddp trainer.devices=2
defaults:
  - default
  - _self_
strategy: ddp
devices: 2
