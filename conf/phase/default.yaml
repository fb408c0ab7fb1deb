# Training phases CD, CO, C2F, FA (Lightning callbacks); they arrive with the learning issue.
{}
