# Lightning Trainer settings; they arrive with the learning issue.
{}
