# Downstream task for evaluation (ugm.tasks plugins); none during training.
name: null
