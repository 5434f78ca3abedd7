# expect: 2:1: expected a mapping, got a list
- table: mini
