table: mini
# café in Latin-1
source: Andrade et al.
