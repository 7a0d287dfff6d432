# Statistics of one generation of an evolution run (snakebot_ros.evolution.stats), the same
# numbers as a row of the run's generations.csv.

uint32 run                      # index of the independent run (0...19 in the paper)
uint64 seed                     # the run's seed
uint32 generation               # 0 = the random initial population

float64 best                    # best fitness of the generation
float64 mean                    # mean fitness
float64 median                  # median fitness
uint32 best_size                # nodes of both trees of the generation's best genome
uint32 evaluations              # trials simulated (elites and repeats of known genomes are not)
float64 seconds                 # wall time of the generation
uint32 blew_up                  # trials whose physics blew up (scored 0)
uint32 failed                   # trials that failed twice (scored 0)
string stop                     # why the run ends after this generation, or empty

string best_genome_json         # the generation's best genome as its snakebot-genome/1 file,
                                # or empty when not known
