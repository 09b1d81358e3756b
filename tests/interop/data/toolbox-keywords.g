## syntactic keywords of FOL_World
QUIT
WAIT
Terminate
