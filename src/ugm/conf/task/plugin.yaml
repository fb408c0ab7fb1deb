# Any other installed task: ugm-evaluate task=plugin task.name=NAME task.init=KIND [task.params.X=...]
name: ???
init: ???
params: {}
