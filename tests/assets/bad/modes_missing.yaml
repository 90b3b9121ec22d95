certgen: 1
name: bad-example
kind: cascade
