certgen
