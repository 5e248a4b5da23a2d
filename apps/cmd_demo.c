/* cmd_demo.c */
