# PointNet++ backbone (ugm.models); its values arrive with the learning issue.
{}
