env: [1, 2
