# @package _global_
# Every training phase (the full method); the other files of this group each leave one out:
#   ugm-train -m ablation=full,wo_cd,wo_co,wo_c2f      (or: make ablations CATEGORY=tops)
